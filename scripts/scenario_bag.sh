# Sourced by the scenario scripts (perturb_accuracy.sh, config_sweep.sh): the bag of scenario
# folder DIR named NAME, <NAME>.bag or else <NAME>.mcap; prints it, or fails with a message.
#   bag=$(scenario_bag "$sim/$s" "$s")
scenario_bag() {
  local f
  for f in "$1/$2.bag" "$1/$2.mcap"; do
    if [ -f "$f" ]; then echo "$f"; return 0; fi
  done
  echo "$2: no $1/$2.bag or .mcap" >&2
  return 2
}
