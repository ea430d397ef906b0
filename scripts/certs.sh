#!/usr/bin/env bash
# Makes the certificates of a swarm that spans hosts: a certificate authority of the swarm
# and, for every [[host]] of GRAPH, a key and a certificate signed by it, whose subject
# alternative names are the addresses of that host's endpoints (each bridge checks the
# name of the host it connects to) and whose common name is the host's name.
#
#   scripts/certs.sh GRAPH [--dir DIR] [--days N]
#
# DIR defaults to the graph file's [tls] dir (relative to the graph file). It then holds
# ca.pem (every host), ca.key (keep it off the hosts: it makes new members), and per host
# <host>.pem and <host>.key (copy each host only its own pair and ca.pem). Existing files
# are kept: delete DIR to start over with a new authority.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
usage() { echo "usage: scripts/certs.sh GRAPH [--dir DIR] [--days N]" >&2; exit 2; }
graph="" dir="" days=825
while [ $# -gt 0 ]; do
  case "$1" in
    --dir) [ $# -ge 2 ] || usage; dir=$2; shift ;;
    --days) [ $# -ge 2 ] || usage; days=$2; shift ;;
    -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
    -*) usage ;;
    *) [ -z "$graph" ] || usage; graph=$1 ;;
  esac
  shift
done
[ -n "$graph" ] || usage
command -v openssl > /dev/null 2>&1 || "$here/scripts/setup.sh" --netns >&2
built swarm || build swarm
"$bin/topology" check "$graph" > /dev/null
if [ -z "$dir" ]; then
  dir=$("$bin/topology" tls-dir "$graph")
  [ -n "$dir" ] || { echo "certs.sh: $graph has no [tls] table: add [tls] dir = \"certs\" (and tls/ endpoints), or give --dir" >&2; exit 2; }
fi
mkdir -p "$dir"
chmod 700 "$dir"
if [ ! -e "$dir/ca.pem" ]; then
  name=$("$bin/topology" name "$graph")
  openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days "$days" \
    -subj "/CN=formation swarm $name CA" -keyout "$dir/ca.key" -out "$dir/ca.pem" 2> /dev/null
  chmod 600 "$dir/ca.key"
  echo "certs.sh: made the authority $dir/ca.pem (keep $dir/ca.key off the hosts)" >&2
fi
while read -r h endpoints; do
  [ -n "$h" ] || continue
  [ -e "$dir/$h.pem" ] && continue
  san=""
  for e in $endpoints; do
    a=${e#*/}; a=${a%:*}; a=${a#[}; a=${a%]}
    if [[ "$a" =~ ^[0-9.]+$ || "$a" == *:* ]]; then san+="${san:+,}IP:$a"; else san+="${san:+,}DNS:$a"; fi
  done
  openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -subj "/CN=$h" \
    -keyout "$dir/$h.key" -out "$dir/$h.csr" 2> /dev/null
  openssl x509 -req -in "$dir/$h.csr" -CA "$dir/ca.pem" -CAkey "$dir/ca.key" -CAcreateserial \
    -days "$days" -out "$dir/$h.pem" \
    -extfile <(printf 'subjectAltName=%s\nextendedKeyUsage=serverAuth,clientAuth\nkeyUsage=digitalSignature,keyEncipherment\n' "$san") 2> /dev/null
  rm -f "$dir/$h.csr"
  chmod 600 "$dir/$h.key"
  echo "certs.sh: host $h: $dir/$h.pem ($san) and $dir/$h.key" >&2
done < <("$bin/topology" hosts "$graph")
