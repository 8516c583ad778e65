//! Pose-graph optimization with our solver (Levenberg-Marquardt, sparse faer LLT beyond
//! `LmParams::dense_max_dim`): the first node is held fixed (the gauge), odometry edges are plain
//! least squares, loop edges carry a robust kernel so one bad loop cannot bend the whole map. The
//! kernel is applied in a second pass started from the plain least-squares solution: applied
//! from the drifted start, a kernel scaled to the loop's noise would mute every loop whose
//! correction is large, i.e. exactly the loops that matter.

use super::GraphParams;
use super::pose_graph::{Edge, PoseGraph};
use crate::error::{Error, Result};
use crate::solver::factors::BetweenFactor;
use crate::solver::{Loss, Problem, SolveReport, Value, VarId};
use nalgebra::DMatrix;

fn between(e: &Edge) -> Result<Box<BetweenFactor>> {
    let s = DMatrix::from_fn(6, 6, |r, c| e.sqrt_info[(r, c)]);
    BetweenFactor::new(VarId(e.from as u64), VarId(e.to as u64), e.from_from_to, s)
        .map(Box::new)
        .ok_or_else(|| Error::Input("pose graph: bad edge information".into()))
}

/// Builds the problem from the graph's current estimates.
fn build(graph: &PoseGraph, loop_loss: Option<Loss>) -> Result<Problem> {
    let mut p = Problem::new();
    for (k, n) in graph.nodes.iter().enumerate() {
        p.add_variable(VarId(k as u64), Value::Pose(n.estimate));
    }
    p.set_constant(VarId(0), true);
    for e in &graph.odometry_edges {
        p.add_factor(between(e)?, None)?;
    }
    for e in &graph.loop_edges {
        p.add_factor(between(e)?, loop_loss)?;
    }
    Ok(p)
}

/// Optimizes the graph in place and returns the solver report (`None` without loop edges: the
/// odometry chain alone is already its own optimum).
pub fn optimize(graph: &mut PoseGraph, params: &GraphParams) -> Result<Option<SolveReport>> {
    if graph.loop_edges.is_empty() || graph.len() < 2 {
        return Ok(None);
    }
    // Plain least squares first: a consistent loop is then met with a small residual, so the
    // robust pass below leaves it alone and only down-weights loops that disagree with the rest.
    let mut p = build(graph, None)?;
    let mut report = p.solve(&params.lm)?;
    if params.loop_loss.is_some() {
        let first = std::mem::replace(&mut p, Problem::new());
        let mut robust = build(graph, params.loop_loss)?;
        for (id, v) in first.values() {
            robust.add_variable(*id, *v);
        }
        let initial_cost = report.initial_cost;
        report = robust.solve(&params.lm)?;
        report.initial_cost = initial_cost;
        p = robust;
    }
    let poses: Vec<_> = (0..graph.len())
        .map(|k| {
            p.value(VarId(k as u64))
                .and_then(Value::as_pose)
                .copied()
                .ok_or_else(|| Error::Input(format!("pose graph: node {k} vanished")))
        })
        .collect::<Result<_>>()?;
    graph.set_estimates(&poses);
    Ok(Some(report))
}
