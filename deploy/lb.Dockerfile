# The compose stack's load balancer: Debian's nginx on the same bookworm base as the service's image
# (docker-compose.yml builds it; `make image` too). It runs as www-data and writes only under /tmp.
ARG BASE_IMAGE=python:3.11-slim-bookworm
FROM ${BASE_IMAGE}
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends nginx tini \
 && rm -rf /var/lib/apt/lists/* /etc/nginx/sites-enabled/*
COPY nginx.conf.template lb-entrypoint.sh /opt/grasp-lb/
USER www-data
EXPOSE 8080
ENTRYPOINT ["tini", "--", "/opt/grasp-lb/lb-entrypoint.sh"]
CMD ["nginx", "-c", "/tmp/nginx.conf", "-g", "daemon off;"]
