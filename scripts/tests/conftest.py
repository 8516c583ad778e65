import os
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
SCRIPTS = HERE.parent
REPO = SCRIPTS.parent
sys.path.insert(0, str(SCRIPTS))

TINY = REPO / "testdata" / "tiny"


@pytest.fixture(scope="session")
def tiny_dir():
    if not (TINY / "meta.json").exists():
        pytest.skip("testdata/tiny missing (run scripts/make_testdata.sh)")
    return TINY


@pytest.fixture(scope="session")
def short_runs(tmp_path_factory):
    """Short, light versions of the four full scenarios (generated once per session).
    MMSIM_SHORT_DIR reuses an existing folder (e.g. the one .ci/run generated)."""
    from mmsim.sim import Config, run

    env = os.environ.get("MMSIM_SHORT_DIR")
    if not env:  # reuse what scripts/gen_scenarios.sh --ci made (scripts/test.sh does that first)
        for cand in (REPO / "data" / "sim-ci", REPO / "data" / "sim_ci"):
            if all((cand / f"{s}_short" / "meta.json").exists() for s in SHORT):
                env = str(cand)
                break
    root = Path(env) if env else tmp_path_factory.mktemp("short")
    out = {}
    for scen, f in SHORT.items():
        d = root / f"{scen}_short"
        if not (d / "meta.json").exists():
            run(Config(scenario=scen, out=str(root), name=f"{scen}_short", seed=1, duration_scale=f,
                       points_scale=0.12, formats=("ros1",), quiet=True))
        out[scen] = d
    return out


# fraction of the motion simulated in the short variants (static start always included)
SHORT = {"office": 0.25, "corridor": 0.1, "hall": 0.1, "street": 0.2}
