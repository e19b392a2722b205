# A multi-host layout on one Docker host: each role in its own container,
# sharing nothing but the Zenoh router. On several machines, run the router
# on one and point the others' --connect at it.
#
#   docker compose -f docker/compose.yaml up --build --abort-on-container-exit
#   rerun rrd merge recordings/compose-*.rrd -o recordings/compose.rrd
#
# The router can be swapped for the official one (image eclipse/zenoh,
# port 7447/tcp): the roles only need its endpoint.
x-role: &role
  build: {context: .., dockerfile: docker/Dockerfile}
  image: imitlang:latest
  depends_on: [router]
  volumes: ["../recordings:/recordings"]

services:
  router:
    build: {context: .., dockerfile: docker/Dockerfile}
    image: imitlang:latest
    command: ["router", "--listen", "tcp/0.0.0.0:7447"]
    expose: ["7447"]
  learner:
    <<: *role
    command: ["learner", "--connect", "tcp/router:7447", "--run", "compose", "--record", "/recordings/compose-learner.rrd"]
  robot:
    <<: *role
    command: ["robot", "--connect", "tcp/router:7447", "--run", "compose", "--record", "/recordings/compose-robot.rrd"]
  demonstrator:
    <<: *role
    depends_on: [router, learner, robot]
    command: ["demonstrator", "--connect", "tcp/router:7447", "--run", "compose", "--seed", "0",
              "--record", "/recordings/compose-demonstrator.rrd", "--json", "/recordings/compose.json"]
