# A campaign small enough to try the machinery: the hotplate's stir-and-heat check (a BT.CPP tree,
# no arm motion) on two seeds.  chembt campaign trees/campaigns/hotplate_smoke.yaml --workers 2
name: hotplate_smoke
runs:
  experiments: [trees/hotplate_check.xml]
  labs: [trees/labs/paper_lab.yaml]
  robots: [panda8]
  seeds: [0, 1]
timeout: 10 min
