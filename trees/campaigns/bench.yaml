# The campaign tools/bench_campaign.py times with 1 worker and with 2: eight short stir-and-heat runs
# (about 20 s each alone on the 2-core machine), each a chembt run in its own process.
name: bench
runs:
  experiments: [trees/campaigns/heat_stir_check.xdl]
  labs: [trees/labs/paper_lab.yaml]
  robots: [panda8]
  seeds: [0, 1, 2, 3, 4, 5, 6, 7]
timeout: 10 min
