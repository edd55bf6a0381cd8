#!/usr/bin/env bash
# Throw-away certificates for Springline's TLS + access-control zenoh setup (docs/security.md).
#   docs/security/make-certs.sh DIR [NAME...]
# Writes DIR/ca.pem (a new certificate authority, its key DIR/ca.key) and DIR/NAME.pem +
# DIR/NAME.key for each NAME (default: router bridge robot service operator viewer). Each
# certificate's common name is its NAME: the access-control policy (router.json5) names
# identities by it. Valid 30 days, for localhost, 127.0.0.1 and NAME (a compose service name).
# For a lab, use your own authority; keep ca.key offline.
set -euo pipefail
dir="${1:?usage: make-certs.sh DIR [NAME...]}"
shift
names=("$@")
[ ${#names[@]} -gt 0 ] || names=(router bridge robot service operator viewer)
mkdir -p "$dir"
cd "$dir"
umask 077
openssl req -x509 -newkey rsa:2048 -nodes -sha256 -days 30 -keyout ca.key -out ca.pem \
  -subj "/CN=springline-ca" 2>/dev/null
for name in "${names[@]}"; do
  openssl req -newkey rsa:2048 -nodes -sha256 -keyout "$name.key" -out "$name.csr" \
    -subj "/CN=$name" 2>/dev/null
  printf 'subjectAltName=DNS:localhost,DNS:%s,IP:127.0.0.1\nextendedKeyUsage=serverAuth,clientAuth\n' \
    "$name" > "$name.ext"
  openssl x509 -req -sha256 -days 30 -in "$name.csr" -CA ca.pem -CAkey ca.key -CAcreateserial \
    -out "$name.pem" -extfile "$name.ext" 2>/dev/null
  rm -f "$name.csr" "$name.ext"
done
rm -f ca.srl
echo "certificates for ${names[*]} in $dir"
