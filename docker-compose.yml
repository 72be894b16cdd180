# muster across hosts, here as containers on one Docker host, secure by default: two
# zenoh routers meshed with each other, one learner with durable state, two allocator
# replicas of the same fleet and a demonstration feeder. Every service is a zenoh client
# of the routers (either one) over mutual TLS with a user and password, and each router's
# access control decides what each identity may do (configs/zenoh/secure/router/,
# docs/security.md). The routers' ports are TLS only.
#
#   scripts/build-images.sh        # the image muster:local, FROM scratch (no registry)
#   docker-compose up -d           # start; `docker-compose ps` shows health
#   docker-compose down -v         # stop and remove everything, the certificates too
#
# On first start the `certs` service makes the fleet's CA and one key, certificate and
# random password per identity (`muster certs`) into the volume `certs`, and keeps them on
# later starts: nothing secret comes from the repository. A remote client takes its files
# (ca.pem, client.pem, client.key, client.password) from there (docs/deploy.md):
#
#   docker cp "$(docker-compose ps -q certs)":/certs ./certs
#
# Environment: MUSTER_IMAGE (muster:local), MUSTER_FLEET (fleet), MUSTER_ROUTER_PUBLISH
# and MUSTER_ROUTER_B_PUBLISH (where router-a's and router-b's port 7447 are published on
# the Docker host: 127.0.0.1:7447 and 127.0.0.1:7448; set "127.0.0.1:" for any free port,
# 0.0.0.0:7447 for other hosts), MUSTER_ROUTER_NAME (an extra name or address in the
# certificates, for clients on other hosts), MUSTER_MEM_LIMIT (1g per container).
# docker-compose.plain.yml is the same stack in plain TCP, for a local trial only.

# Every container: a read-only root file system (the writable places are the volumes and
# a small /tmp in memory), no new privileges, no capabilities at all, and memory and
# process limits (MUSTER_MEM_LIMIT; 256 processes). cli/tests/it/compose.rs checks
# each running container for them (`docker inspect`).
x-hardening: &hardening
  read_only: true
  security_opt: ["no-new-privileges:true"]
  cap_drop: [ALL]
  mem_limit: ${MUSTER_MEM_LIMIT:-1g}
  pids_limit: 256 # an integer: compose 1.29 takes no variable here
  tmpfs: ["/tmp:size=64m,mode=1777"]

x-service: &service
  <<: *hardening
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
    <<: *hardening
    image: ${MUSTER_IMAGE:-muster:local}
    # Once: the CA, and a key, certificate and random password per identity (learner,
    # allocator, producer, client, dashboard, ros2, router, router-a, router-b; each
    # certificate names localhost, 127.0.0.1 and its identity, so the routers are
    # `router-a` and `router-b` on the network) with the routers' password dictionary;
    # existing files are kept.
    command: ["/bin/muster", "certs", "-o", "/certs", "-n", "${MUSTER_ROUTER_NAME:-localhost}"]
    restart: "no"
    volumes:
      - certs:/certs

  # Two routers meshed with each other (zenoh's router-to-router links, mutual TLS,
  # passwords and access control on both, each with its own certificate): every service
  # lists both, so either may go while the other carries the fleet. On separate hosts,
  # run the same commands with router-a's address (docs/deploy.md).
  router-a:
    <<: *service
    # router-b connects to router-a (one link per pair: zenoh refuses a second), and
    # keeps trying to while router-a is away, so the mesh heals whichever one restarts.
    command: ["/bin/muster", "serve", "router", "-c", "/configs/zenoh/secure/router/router.json5",
              "--identity", "router-a"]
    ports:
      - "${MUSTER_ROUTER_PUBLISH:-127.0.0.1:7447}:7447"
    depends_on:
      certs: { condition: service_completed_successfully }
    healthcheck:
      <<: *health
      test: ["CMD", "/bin/muster", "health", "--role", "router",
             "-c", "/configs/zenoh/secure/router/client.json5", "-e", "tls/127.0.0.1:7447"]

  router-b:
    <<: *service
    command: ["/bin/muster", "serve", "router", "-c", "/configs/zenoh/secure/router/router.json5",
              "--identity", "router-b", "-e", "tls/router-a:7447"]
    ports:
      - "${MUSTER_ROUTER_B_PUBLISH:-127.0.0.1:7448}:7447"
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
      router-a: { condition: service_healthy }
      router-b: { condition: service_healthy }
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
      router-a: { condition: service_healthy }
      router-b: { condition: service_healthy }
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
      router-a: { condition: service_healthy }
      router-b: { condition: service_healthy }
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
    <<: *hardening
    image: ${MUSTER_IMAGE:-muster:local}
    profiles: ["ros2"]
    restart: unless-stopped
    network_mode: host
    working_dir: /
    volumes:
      - certs:/certs:ro
    command: ["/bin/muster", "ros2", "-e", "tls/127.0.0.1:7447", "-e", "tls/127.0.0.1:7448"]
    environment:
      MUSTER_FLEET: ${MUSTER_FLEET:-fleet}
      MUSTER_LOG: ${MUSTER_LOG:-info}
      MUSTER_ZENOH_CONFIG: /configs/zenoh/secure/router/ros2.json5
      ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}
      ROS_AUTOMATIC_DISCOVERY_RANGE: ${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
    depends_on:
      router-a: { condition: service_healthy }
      router-b: { condition: service_healthy }

networks:
  bus: {}

volumes:
  certs: {}
  learner-state: {}
