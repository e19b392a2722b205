# A multi-host layout on one Docker host: each role in its own container,
# sharing nothing but the Zenoh router, which is the official one
# (eclipse/zenoh) with the configuration `imitlang credentials` writes:
# user/password authentication and the access control of
# imitlang.services.security. On several machines, run the router on one and
# point the others' --connect at it. First make the credentials (once, and
# keep docker/auth private: it holds every role's password):
#
#   imitlang credentials --out docker/auth --mount /etc/imitlang
#   docker compose -f docker/compose.yaml up --build --abort-on-container-exit
#   rerun rrd merge recordings/compose-*.rrd -o recordings/compose.rrd
#
# Each service mounts docker/auth read-only at /etc/imitlang and logs in as
# its own role; `restart: on-failure` starts a failed role again (the
# learner takes up its data volume).
x-role: &role
  build: {context: .., dockerfile: docker/Dockerfile}
  image: imitlang:latest
  depends_on: [router]
  restart: on-failure
  volumes: ["../recordings:/recordings", "./auth:/etc/imitlang:ro"]

services:
  router:
    image: eclipse/zenoh:1.10.2
    command: ["-c", "/etc/imitlang/router.json5"]
    volumes: ["./auth:/etc/imitlang:ro"]
    expose: ["7447"]
    restart: on-failure
  learner:
    <<: *role
    command: ["learner", "--connect", "tcp/router:7447", "--run", "compose", "--auth", "/etc/imitlang",
              "--data-dir", "/data/learner", "--record", "/recordings/compose-learner.rrd"]
    volumes: ["../recordings:/recordings", "./auth:/etc/imitlang:ro", "learner-data:/data"]
  robot:
    <<: *role
    command: ["robot", "--connect", "tcp/router:7447", "--run", "compose", "--auth", "/etc/imitlang",
              "--record", "/recordings/compose-robot.rrd"]
  demonstrator:
    <<: *role
    depends_on: [router, learner, robot]
    restart: "no"
    command: ["demonstrator", "--connect", "tcp/router:7447", "--run", "compose", "--auth", "/etc/imitlang",
              "--seed", "0", "--record", "/recordings/compose-demonstrator.rrd", "--json", "/recordings/compose.json"]

volumes:
  learner-data: {}
