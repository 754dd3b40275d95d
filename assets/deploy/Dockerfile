# A container image of incise on Debian 12, built with the README's set-up command. Build it
# from the repository's top folder:
#   docker build -f assets/deploy/Dockerfile -t incise .
# The image's entry point is the incise command (for example `incise sweep ... --shard 4`).
FROM debian:12
ENV DEBIAN_FRONTEND=noninteractive
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends sudo ca-certificates \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/incise
COPY . /opt/incise
RUN bash .ci/setup && ln -s /opt/incise/build/app/incise /usr/local/bin/incise \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /work
ENTRYPOINT ["incise"]
