# The paper's bench for solubility curves (chembt campaign trees/campaigns/solubility_curves.yaml): paper_lab
# with the sucrose beaker holding potassium nitrate instead, and more alum (a curve's hottest point
# dissolves about 40 g of either in the dish).
# Why still the Petri dish, and what it costs (issues 19.4, 22.4): the open dish loses water while hot, and the
# crystals grow back only as fast as the solution's excess over saturation lets them, so the solution stays
# supersaturated by about E / (W k) (E the evaporation, W the water, k the crystals' growth) and the last crystals
# vanish with too little water: the 70 °C points come out 2.5-5.4 % high against the simulator's truth. By
# chembt.sim.thermal.evaporation_g_per_s at 70 °C (room 21 °C, 45 % humidity, 0.05 m/s draught, 300 rpm, the open
# surface the vessel's inner radius) this dish loses 47 g/h, a 250 mL beaker (70 mm across) 30 g/h, a 100 mL beaker
# (52 mm) 17 g/h. The narrow beaker is the chemist's fix, but the solid's pour does not land in one yet: the pour
# holds the stock's lip over the target's centre, and the powder, leaving it at speed, crosses the target's rim
# 25-37 mm from the centre (all of 38 g missed a 100 mL beaker; 30 g missed a 250 mL beaker in 2 of 5 runs).
# Nor would the narrow beaker alone make 2 %: with the powder put into a 100 mL beaker (a funnel emulated in a
# diagnostic run) the supersaturation fell to +1..+2.7 %, and the 70 °C points came out KNO3 +1.0, -1.1 and +1.9 %,
# alum -4.8, -2.3 and +0.0 % (seeds 0, 1, 2): no longer high, but the water count's own error (+0.2..+0.8 g: the
# water beaker's own evaporation counted as poured) and the end point's extrapolation over looks that evaporation
# had left at nearly the same water were then the larger terms. A cover (a watch glass lifted only to pour) is the
# fix that needs no narrow mouth.
# The paper's bench (Yoshikawa et al., "Chemistry Lab Automation via Constrained Task and
# Motion Planning"): a Franka Panda with the 8th joint at the wrist, an IKA RET
# control-visc hotplate-stirrer with its built-in scale and a Petri dish with a stir bar on
# it, a Sartorius precision balance with the water beaker on it, and beakers of solid.
# World frame: robot base at the origin, x away from the robot, z up, table top at z = 0.
name: curves_lab
description: Panda arm, IKA hotplate-stirrer-scale with a Petri dish, Sartorius balance, beakers of water and solids.

table:
  size: [1.4 m, 1.4 m]
  center: [0.35, 0.0]
  thickness: 40 mm

robot:
  model: panda8
  base: {xyz: [0, 0, 0], yaw: 0 deg}

# Intel RealSense D435i colour stream (640x480, about 42.5 degrees vertical field of view),
# mounted on the gripper beside the fingers, looking along the approach direction.
camera:
  link: tcp
  width: 640
  height: 480
  fov_y: 42.5 deg
  mount: {xyz: [0.065, 0.0, -0.09], rpy: [0, 0, 0]}
  near: 30 mm
  far: 3 m

devices:
  - id: hotplate
    model: ika_ret_control_visc
    port: sim
    serial: {baudrate: 9600, bytesize: 7, parity: E, stopbits: 1}
    pose: {xy: [0.52, -0.28], yaw: 0 deg}
    size: [270 mm, 160 mm, 105 mm]
    max_temperature: 340 °C
  - id: balance
    model: sartorius_entris
    port: sim
    serial: {baudrate: 9600, bytesize: 8, parity: N, stopbits: 1}
    pose: {xy: [0.50, 0.30], yaw: 0 deg}
    size: [300 mm, 220 mm, 80 mm]

vessels:
  - id: dish
    kind: petri_dish
    radius: 45 mm
    height: 16 mm
    wall: 1.5 mm
    capacity: 70 mL
    max_carry: 0 mL
    tag: {id: 0, size: 30 mm}
    stands_on: hotplate
    stir_bar: true
    max_temperature: 120 °C
  - id: water_beaker
    kind: beaker
    radius: 35 mm
    height: 95 mm
    wall: 2 mm
    capacity: 250 mL
    max_carry: 200 mL
    tag: {id: 1, size: 30 mm}
    stands_on: balance
    contents: {water: 150 mL}
  - id: nacl_beaker
    kind: beaker
    radius: 26 mm
    height: 70 mm
    capacity: 100 mL
    max_carry: 100 mL
    tag: {id: 2, size: 25 mm}
    pose: {xy: [0.62, -0.02]}
    contents: {nacl: 60 g}
  - id: kno3_beaker
    kind: beaker
    radius: 26 mm
    height: 70 mm
    capacity: 100 mL
    max_carry: 100 mL
    tag: {id: 3, size: 25 mm}
    pose: {xy: [0.62, 0.10]}
    contents: {kno3: 70 g}
  - id: alum_beaker
    kind: beaker
    radius: 26 mm
    height: 70 mm
    capacity: 100 mL
    max_carry: 100 mL
    tag: {id: 4, size: 25 mm}
    pose: {xy: [0.30, -0.45]}
    contents: {alum: 70 g}

# Where each XDL reagent's stock is (XDL reagent name -> vessel id).
reagents:
  water: water_beaker
  sodium chloride: nacl_beaker
  NaCl: nacl_beaker
  potassium nitrate: kno3_beaker
  KNO3: kno3_beaker
  potassium alum: alum_beaker
  alum: alum_beaker
