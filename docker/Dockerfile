# One image for every role: the router, the learner, the robot, the demonstrator.
FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 PIP_NO_CACHE_DIR=1 RERUN_ANALYTICS=off \
    NUMBA_CACHE_DIR=/var/cache/imitlang/numba
WORKDIR /opt/imitlang
COPY pyproject.toml README.md ./
COPY imitlang ./imitlang
COPY services ./services
RUN pip install . && mkdir -p /recordings /var/cache/imitlang/numba
ENTRYPOINT ["imitlang"]
