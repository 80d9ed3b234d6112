# The van_der_pol plant (forced Van der Pol oscillator with a mismatched coupling;
#   docs/plants.md) with gains tuned for dsmc by
#   ndsmc-tune --mode dsmc --plant van_der_pol --params config/*.yaml --x0-grid -2.5:2.5:11 --budget 900 --seed 0
# (900 candidates, 188 s): converged 85/121 -> 121/121 in dsmc.
# Use it after the config files: --params config/*.yaml config/plants/van_der_pol.yaml
plant_sim:
  ros__parameters:
    model: van_der_pol
neural_observer:
  ros__parameters:
    eta: 16.51731871077332
    rho: 18.337654720379717
controller:
  ros__parameters:
    dsmc.k:
    - 80.88400463042032
    - 7.220386924312486
    - 0.3833957951942366
    dsmc.lam:
    - 92.75434602366134
    - 2.036426547627828
    h1: 14.592048341049908
    h2: 0.053528307060118144
