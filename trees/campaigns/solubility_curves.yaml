# Solubility curves of potassium nitrate and potassium alum from 25 to 70 °C: one dish per temperature, three
# seeds each; the campaign fits van 't Hoff (ln x against 1/T) per solute and plots the points against the
# literature. Each point's solute is what about 30 g of water dissolves at that temperature (25 g for alum at
# 70 °C, to fit the dish) and its first water about 80 % of that (see trees/solubility_curve_alum.xdl).
#   chembt campaign trees/campaigns/solubility_curves.yaml --workers 2
name: solubility_curves
runs:
  experiments:
    - path: trees/solubility_curve_kno3.xdl
      parameters:
        - {temperature: 25 °C, solute_mass: 11.4 g, water: 24 mL}
        - {temperature: 40 °C, solute_mass: 18.6 g, water: 24 mL}
        - {temperature: 55 °C, solute_mass: 27.9 g, water: 24 mL}
        - {temperature: 70 °C, solute_mass: 38.9 g, water: 24 mL}
    - path: trees/solubility_curve_alum.xdl
      parameters:
        - {temperature: 25 °C, solute_mass: 4.3 g, water: 24 mL}
        - {temperature: 40 °C, solute_mass: 8.1 g, water: 24 mL}
        - {temperature: 55 °C, solute_mass: 17.2 g, water: 24 mL}
        - {temperature: 70 °C, solute_mass: 32.9 g, water: 20 mL}
  labs: [trees/campaigns/curves_lab.yaml]
  robots: [panda8]
  seeds: [0, 1, 2]
timeout: 45 min
