#!/bin/sh
# Write nginx's configuration from the template and the environment, then run the command (nginx).
#   GRASP_LB_UPSTREAM   host:port of the API replicas (one DNS name, every replica's address), default api:8000
#   GRASP_LB_MAX_BODY   largest request body, default 33m (the service's 32 MiB upload limit and the form's framing)
#   GRASP_LB_TIMEOUT    seconds to wait for a replica's answer, default 60
# The resolver is the engine's DNS server from /etc/resolv.conf (docker: 127.0.0.11; podman: the network's
# gateway), so that nginx looks the replicas up again as they restart, rather than once at its start.
set -eu
resolver="$(awk '$1 == "nameserver" { print $2; exit }' /etc/resolv.conf)"
sed -e "s|@RESOLVER@|${resolver:?no nameserver in /etc/resolv.conf}|" \
    -e "s|@UPSTREAM@|${GRASP_LB_UPSTREAM:-api:8000}|" \
    -e "s|@MAX_BODY@|${GRASP_LB_MAX_BODY:-33m}|" \
    -e "s|@TIMEOUT@|${GRASP_LB_TIMEOUT:-60}|" \
    /opt/grasp-lb/nginx.conf.template > /tmp/nginx.conf
exec "$@"
