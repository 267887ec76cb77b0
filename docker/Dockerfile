# x86-64 development image: builds NOVA and runs its whole test suite.
#   docker build -f docker/Dockerfile -t nova-dev .   &&   docker run --rm nova-dev
FROM python:3.11-slim-bookworm

RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
        build-essential git libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /nova
COPY . .
ENV MUJOCO_GL=egl
CMD ["bash", "scripts/test.sh"]
