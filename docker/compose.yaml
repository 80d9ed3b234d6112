# The ndsmc graph as four services on one ROS domain: recorder, controller, observer
# and plant, each its own container from the image docker/build.sh makes.
#
#   bash docker/build.sh
#   NDSMC_UID=$(id -u) NDSMC_GID=$(id -g) NDSMC_BAG=compose_1 \
#       docker compose -f docker/compose.yaml up --abort-on-container-exit
#   bash docker/run.sh -- ndsmc-analyze bags/compose_1      # metrics, figures, report.md
#
# The plant runs MODE's loop in real time for DURATION seconds and exits; with
# --abort-on-container-exit compose then stops the others (the recorder closes the bag
# on SIGTERM). DDS finds the services on the compose network (SUBNET discovery); a
# hardware driver on the host or the LAN joins with the same ROS_DOMAIN_ID once the
# services use `network_mode: host` instead. The bag lands in ../bags/NDSMC_BAG (an
# existing name is refused: pick a new one per run).
x-node: &node
  image: ${NDSMC_IMAGE:-ndsmc:latest}
  # the bag belongs to the caller (NDSMC_UID/NDSMC_GID), as with docker/run.sh
  user: "${NDSMC_UID:-1000}:${NDSMC_GID:-1000}"
  environment:
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-42}
    ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
    PYTHONUNBUFFERED: "1"
  volumes:
    - ../config:/ndsmc/config:ro
  networks: [ros]
  init: true
  stop_signal: SIGINT
  stop_grace_period: 20s

services:
  recorder:
    <<: *node
    volumes:
      - ../config:/ndsmc/config:ro
      - ../bags:/ndsmc/bags
    command:
      - ros2_ws/install/ndsmc/lib/ndsmc/recorder
      - --ros-args
      - -p
      - output:=bags/${NDSMC_BAG:-compose}
      - -p
      - "custom_data:=['mode=${MODE:-dsmc}','timing=real_time','duration=${DURATION:-10.0}','sim=true','domain_id=${ROS_DOMAIN_ID:-42}']"
      - -p
      - "params_files:=['config/common.yaml','config/plant_sim.yaml','config/neural_observer.yaml','config/controller.yaml']"

  controller:
    <<: *node
    command:
      - ros2_ws/install/ndsmc/lib/ndsmc/controller
      - --ros-args
      - --params-file
      - config/common.yaml
      - --params-file
      - config/controller.yaml
      - -p
      - controller:mode:=${MODE:-dsmc}

  observer:
    <<: *node
    command:
      - ros2_ws/install/ndsmc/lib/ndsmc/neural_observer
      - --ros-args
      - --params-file
      - config/common.yaml
      - --params-file
      - config/neural_observer.yaml

  plant:
    <<: *node
    depends_on: [recorder, controller, observer]
    command:
      - ros2_ws/install/ndsmc/lib/ndsmc/plant_sim
      - --ros-args
      - --params-file
      - config/common.yaml
      - --params-file
      - config/plant_sim.yaml
      - -p
      - plant_sim:timing:=real_time
      - -p
      - plant_sim:duration:=${DURATION:-10.0}
      - -p
      - "plant_sim:wait_for:=['neural_observer','controller','recorder']"
      - -p
      - plant_sim:wait_for_recorder:=recorder

networks:
  ros: {}
