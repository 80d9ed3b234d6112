# The pendulum plant (inverted pendulum with viscous and Coulomb friction on a vibrating base;
#   docs/plants.md) with gains tuned for dsmc by
#   ndsmc-tune --mode dsmc --plant pendulum --params config/*.yaml --x0-grid -2.5:2.5:11 --budget 900 --seed 0
# (900 candidates, 316 s): converged 1/121 -> 121/121 in dsmc.
# Use it after the config files: --params config/*.yaml config/plants/pendulum.yaml
plant_sim:
  ros__parameters:
    model: pendulum
neural_observer:
  ros__parameters:
    eta: 1.9116679720413903
    rho: 29.88818389015831
controller:
  ros__parameters:
    dsmc.k:
    - 96.75136091509194
    - 4.388035413057917
    - 0.5269456682890912
    dsmc.lam:
    - 13.762184652427804
    - 1.0786119942095935
    h1: 9.799993474913272
    h2: 0.2988384629499655
