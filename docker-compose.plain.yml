# A PLAIN-TCP variant of docker-compose.yml for a local trial only: no TLS, no
# authentication, no access control (anyone who reaches the router's port can publish
# weight updates). Use docker-compose.yml, the secure stack, for anything else.
#
#   docker-compose -f docker-compose.plain.yml up -d
#
# muster across hosts, here as containers on one Docker host: zenoh's router, one
# learner with durable state, two allocator replicas of the same fleet and a
# demonstration feeder. Every service is a zenoh client of the router (one session
# each, configs/zenoh/router-service.json5); remote clients connect to the router too.
#
#   scripts/build-images.sh        # the image muster:local, FROM scratch (no registry)
#   docker-compose up -d           # start; `docker-compose ps` shows health
#   docker-compose down -v         # stop and remove everything, the state volume too
#
# Environment: MUSTER_IMAGE (muster:local), MUSTER_FLEET (fleet), MUSTER_ROUTER_PUBLISH
# (where the router's port 7447 is published on the Docker host: 127.0.0.1:7447; set
# "127.0.0.1:" for any free port, 0.0.0.0:7447 for other hosts).

x-service: &service
  image: ${MUSTER_IMAGE:-muster:local}
  restart: unless-stopped
  networks: [bus]
  environment: &environment
    MUSTER_FLEET: ${MUSTER_FLEET:-fleet}
    MUSTER_ZENOH_CONFIG: /configs/zenoh/router-service.json5
    # Containers do not share /dev/shm here: zenoh only, no iceoryx2.
    MUSTER_NO_IPC: "true"
    MUSTER_LOG: ${MUSTER_LOG:-info}

x-health: &health
  interval: 2s
  timeout: 5s
  retries: 30
  start_period: 2s

services:
  router:
    image: ${MUSTER_IMAGE:-muster:local}
    restart: unless-stopped
    networks: [bus]
    command: ["/bin/muster", "serve", "router", "-c", "/configs/zenoh/router.json5"]
    ports:
      - "${MUSTER_ROUTER_PUBLISH:-127.0.0.1:7447}:7447"
    healthcheck:
      <<: *health
      test: ["CMD", "/bin/muster", "health", "--role", "router", "-e", "tcp/127.0.0.1:7447"]

  learner:
    <<: *service
    command:
      - /bin/muster-learner
      - --settings=/configs/learner.toml
      - --id=learner
      - --state-dir=/var/lib/muster
    volumes:
      - learner-state:/var/lib/muster
    depends_on:
      router: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: ["CMD", "/bin/muster", "health", "--role", "learner", "--id", "learner"]

  allocator-a:
    <<: *service
    command: ["/bin/muster-allocator", "--settings=/configs/allocator.toml", "--id=allocator-a"]
    depends_on:
      router: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: ["CMD", "/bin/muster", "health", "--role", "allocator", "--id", "allocator-a"]

  allocator-b:
    <<: *service
    command: ["/bin/muster-allocator", "--settings=/configs/allocator.toml", "--id=allocator-b"]
    depends_on:
      router: { condition: service_healthy }
    healthcheck:
      <<: *health
      test: ["CMD", "/bin/muster", "health", "--role", "allocator", "--id", "allocator-b"]

  feeder:
    <<: *service
    # Simulated demonstrations, acknowledged and retried (a new producer id per start).
    command: ["/bin/muster", "feed", "--rate", "${MUSTER_FEED_RATE:-50}", "--batch", "10"]
    depends_on:
      learner: { condition: service_healthy }

networks:
  bus: {}

volumes:
  learner-state: {}
