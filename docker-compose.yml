# muster across hosts, here as containers on one Docker host, secure by default: zenoh's
# router, one learner with durable state, two allocator replicas of the same fleet and a
# demonstration feeder. Every service is a zenoh client of the router over mutual TLS with
# a user and password, and the router's access control decides what each identity may do
# (configs/zenoh/secure/router/, docs/security.md). The router's port is TLS only.
#
#   scripts/build-images.sh        # the image muster:local, FROM scratch (no registry)
#   docker-compose up -d           # start; `docker-compose ps` shows health
#   docker-compose down -v         # stop and remove everything, the certificates too
#
# On first start the `certs` service makes the fleet's CA and one key and certificate per
# identity (`muster certs`) into the volume `certs`, and keeps them on later starts. A
# remote client takes its files from there (docs/deploy.md):
#
#   docker cp "$(docker-compose ps -q certs)":/certs ./certs
#
# Environment: MUSTER_IMAGE (muster:local), MUSTER_FLEET (fleet), MUSTER_ROUTER_PUBLISH
# (where the router's port 7447 is published on the Docker host: 127.0.0.1:7447; set
# "127.0.0.1:" for any free port, 0.0.0.0:7447 for other hosts), MUSTER_ROUTER_NAME (an
# extra name or address in the router's certificate, for clients on other hosts).
# docker-compose.plain.yml is the same stack in plain TCP, for a local trial only.

x-service: &service
  image: ${MUSTER_IMAGE:-muster:local}
  restart: unless-stopped
  networks: [bus]
  # The profiles' paths (certs/..., configs/...) are relative to the working directory.
  working_dir: /
  volumes:
    - certs:/certs:ro
  environment: &environment
    MUSTER_FLEET: ${MUSTER_FLEET:-fleet}
    # Containers do not share /dev/shm here: zenoh only, no iceoryx2.
    MUSTER_NO_IPC: "true"
    MUSTER_LOG: ${MUSTER_LOG:-info}

x-health: &health
  interval: 2s
  timeout: 5s
  retries: 30
  start_period: 2s

services:
  certs:
    image: ${MUSTER_IMAGE:-muster:local}
    # Once: the CA and learner, allocator, producer, client and router (each certificate
    # names localhost, 127.0.0.1 and its identity, so the router is `router` on the
    # network); existing files are kept.
    command: ["/bin/muster", "certs", "-o", "/certs", "-n", "${MUSTER_ROUTER_NAME:-localhost}"]
    restart: "no"
    volumes:
      - certs:/certs

  router:
    <<: *service
    command: ["/bin/muster", "serve", "router", "-c", "/configs/zenoh/secure/router/router.json5"]
    ports:
      - "${MUSTER_ROUTER_PUBLISH:-127.0.0.1:7447}:7447"
    depends_on:
      certs: { condition: service_completed_successfully }
    healthcheck:
      <<: *health
      test: ["CMD", "/bin/muster", "health", "--role", "router",
             "-c", "/configs/zenoh/secure/router/client.json5", "-e", "tls/127.0.0.1:7447"]

  learner:
    <<: *service
    command:
      - /bin/muster-learner
      - --settings=/configs/learner.toml
      - --id=learner
      - --state-dir=/var/lib/muster
    environment:
      <<: *environment
      MUSTER_ZENOH_CONFIG: /configs/zenoh/secure/router/learner.json5
    volumes:
      - certs:/certs:ro
      - learner-state:/var/lib/muster
    depends_on:
      router: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: ["CMD", "/bin/muster", "health", "--role", "learner", "--id", "learner"]

  allocator-a:
    <<: *service
    command: ["/bin/muster-allocator", "--settings=/configs/allocator.toml", "--id=allocator-a"]
    environment:
      <<: *environment
      MUSTER_ZENOH_CONFIG: /configs/zenoh/secure/router/allocator.json5
    depends_on:
      router: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: ["CMD", "/bin/muster", "health", "--role", "allocator", "--id", "allocator-a"]

  allocator-b:
    <<: *service
    command: ["/bin/muster-allocator", "--settings=/configs/allocator.toml", "--id=allocator-b"]
    environment:
      <<: *environment
      MUSTER_ZENOH_CONFIG: /configs/zenoh/secure/router/allocator.json5
    depends_on:
      router: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: ["CMD", "/bin/muster", "health", "--role", "allocator", "--id", "allocator-b"]

  feeder:
    <<: *service
    # Simulated demonstrations, acknowledged and retried (a new producer id per start).
    command: ["/bin/muster", "feed", "--rate", "${MUSTER_FEED_RATE:-50}", "--batch", "10"]
    environment:
      <<: *environment
      MUSTER_ZENOH_CONFIG: /configs/zenoh/secure/router/producer.json5
    depends_on:
      learner: { condition: service_healthy }

  # Optional (`docker-compose --profile ros2 up -d`): the ROS 2 node (docs/ros2.md) on the
  # Docker host's network, so ROS 2 nodes of the host reach it by DDS; DDS discovery stays
  # on the host's loopback (ROS_AUTOMATIC_DISCOVERY_RANGE, default LOCALHOST), and the node
  # reaches the router through its published port with the `ros2` identity.
  ros2:
    image: ${MUSTER_IMAGE:-muster:local}
    profiles: ["ros2"]
    restart: unless-stopped
    network_mode: host
    working_dir: /
    volumes:
      - certs:/certs:ro
    command: ["/bin/muster", "ros2", "-e", "tls/127.0.0.1:7447"]
    environment:
      MUSTER_FLEET: ${MUSTER_FLEET:-fleet}
      MUSTER_LOG: ${MUSTER_LOG:-info}
      MUSTER_ZENOH_CONFIG: /configs/zenoh/secure/router/ros2.json5
      ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}
      ROS_AUTOMATIC_DISCOVERY_RANGE: ${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
    depends_on:
      router: { condition: service_healthy }

networks:
  bus: {}

volumes:
  certs: {}
  learner-state: {}
