# Solubility curves of potassium nitrate and potassium alum from 25 to 70 °C: one vessel per temperature, three
# seeds each, each point measured blind (trees/solubility_curve_kno3.xdl); the campaign fits van 't Hoff (ln x
# against 1/T) per solute and plots the points against the literature. Each point's solute is what about 28 g of
# water dissolves at that temperature by the handbook (24 g for alum at 70 °C, to fit the Petri dish the bench had;
# the seed's sample is off the handbook by up to 15 %), its first water a third of the solute's mass
# (tools/eval_solubility.py's choice: what 300 g per 100 g would need).
# The hot points (issues 19.4, 22.4): in the open Petri dish (47 g of water an hour at 70 °C) the solution stayed
# supersaturated and the 70 °C points came out 2.5-5.4 % high; curves_lab.yaml heats each point in a 100 mL beaker
# (17 g/h) instead. Whole runs of the 70 °C points on it (simulator truth, seeds 0-2, code d34fdda): KNO3 -0.5,
# -0.6, +0.4 %, alum +0.8, +0.4, +0.4 % (status7-hot2.md).
#   chembt campaign trees/campaigns/solubility_curves.yaml --workers 2
name: solubility_curves
runs:
  experiments:
    - path: trees/solubility_curve_kno3.xdl
      parameters:
        - {temperature: 25 °C, solute_mass: 10.7 g, water: 3.6 mL}
        - {temperature: 40 °C, solute_mass: 17.9 g, water: 6 mL}
        - {temperature: 55 °C, solute_mass: 27.1 g, water: 9 mL}
        - {temperature: 70 °C, solute_mass: 38.2 g, water: 12.7 mL}
    - path: trees/solubility_curve_alum.xdl
      parameters:
        - {temperature: 25 °C, solute_mass: 4 g, water: 1.3 mL}
        - {temperature: 40 °C, solute_mass: 7.9 g, water: 2.6 mL}
        - {temperature: 55 °C, solute_mass: 17.6 g, water: 5.9 mL}
        - {temperature: 70 °C, solute_mass: 36.6 g, water: 12.2 mL}
  labs: [trees/campaigns/curves_lab.yaml]
  robots: [panda8]
  seeds: [0, 1, 2]
timeout: 45 min
