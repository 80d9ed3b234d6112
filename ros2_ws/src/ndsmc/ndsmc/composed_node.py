"""plant_sim, neural_observer and controller as nodes of one process and one executor.

As a user composes nodes into a container: one process, one executor, the three loop
nodes each with its own name, its own section of the parameter files and its own
node-qualified ``-p`` overrides, exactly as when each runs alone
(``node_support.run_nodes``). ``run_loop.sh --composed`` starts it in place of the
three processes; separate processes stay the default. Its exit status is the largest
of the three nodes'.

    composed --ros-args --params-file config/common.yaml
        --params-file config/plant_sim.yaml --params-file config/neural_observer.yaml
        --params-file config/controller.yaml   (one command line)
"""

from ndsmc import node_support
from ndsmc.controller_node import ControllerNode
from ndsmc.observer_node import ObserverNode
from ndsmc.plant_sim_node import PlantSim

#: Built in this order: the subscribers of /plant/state first, as run_loop.sh starts them.
NODES = (ControllerNode, ObserverNode, PlantSim)


def main(args=None):
    node_support.run_nodes(NODES, args)


if __name__ == '__main__':
    main()
