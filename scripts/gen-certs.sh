#!/usr/bin/env bash
# Generate the certificates of muster's secure zenoh profile (configs/zenoh/secure/):
# a certificate authority and one key, certificate and random password per identity,
# with OpenSSL (3.x); the same files as `muster certs`.
#
#   scripts/gen-certs.sh [-o DIR] [-i NAME]... [-s SAN]... [--days N] [--force]
#
#   -o DIR     output directory (default: certs)
#   -i NAME    an identity to issue, used as the certificate's common name, which is
#              what zenoh's access control matches, and its zenoh user name
#              (repeatable; default: learner allocator producer client dashboard ros2
#              router router-a router-b)
#   -s SAN     an extra subjectAltName of every certificate issued by this run:
#              DNS:name, IP:address, or a bare host name or IP address (repeatable).
#              Every certificate already names localhost, 127.0.0.1, ::1 and its
#              identity (e.g. DNS:learner, handy for container service names).
#   --days N   validity of the certificates issued (default 365; the CA gets 3650)
#   --force    replace the CA and every identity named (default: keep the files that
#              exist, so a later run with -i issues new identities from the same CA)
#
# Files (fixed names, keys are PKCS#8 EC P-256, certificates PEM X.509 v3):
#   DIR/ca.pem             the CA certificate: root_ca_certificate of every profile
#   DIR/ca.key             the CA key: only needed to issue certificates, keep it offline
#   DIR/NAME.pem DIR/NAME.key   one certificate and key per identity
#   DIR/NAME.password      a random password per identity (32 letters and digits, 0600;
#                          kept unless --force), which the profiles read
#   DIR/credentials.txt    the routers' dictionary: NAME:PASSWORD per NAME.password (0600)
#
# Leaf certificates carry serverAuth and clientAuth (every zenoh peer both accepts and
# opens TLS links), a subjectAltName matching how peers connect (zenoh verifies it with
# verify_name_on_connect) and basicConstraints CA:FALSE; the CA has CA:TRUE.
set -euo pipefail

out=certs
days=365
ca_days=3650
force=0
ids=()
sans=()

usage() {
    sed -n '2,/^set -euo/p' "$0" | sed -e '$d' -e 's/^# \{0,1\}//'
}

die() {
    echo "gen-certs.sh: $*" >&2
    exit 1
}

while [ $# -gt 0 ]; do
    case "$1" in
        -o | --out) [ $# -ge 2 ] || die "$1 needs a directory"; out=$2; shift 2 ;;
        -i | --identity) [ $# -ge 2 ] || die "$1 needs a name"; ids+=("$2"); shift 2 ;;
        -s | --san) [ $# -ge 2 ] || die "$1 needs a name or address"; sans+=("$2"); shift 2 ;;
        --days) [ $# -ge 2 ] || die "$1 needs a number"; days=$2; shift 2 ;;
        --force) force=1; shift ;;
        -h | --help) usage; exit 0 ;;
        *) die "unknown argument '$1' (see --help)" ;;
    esac
done

command -v openssl >/dev/null || die "openssl not found"
[[ "$days" =~ ^[1-9][0-9]*$ ]] || die "--days must be a positive number, not '$days'"
[ ${#ids[@]} -gt 0 ] || ids=(learner allocator producer client dashboard ros2 router router-a router-b)
for id in "${ids[@]}"; do
    [[ "$id" =~ ^[A-Za-z0-9][A-Za-z0-9._-]*$ ]] || die "bad identity name '$id'"
    [ "$id" != ca ] || die "'ca' is the name of the authority, not an identity"
done

# subjectAltName entries: the loopback names, the extra ones (bare values typed as IP
# or DNS), then the identity's own name.
alt="DNS:localhost,IP:127.0.0.1,IP:::1"
for s in "${sans[@]+"${sans[@]}"}"; do
    case "$s" in
        DNS:?* | IP:?*) ;;
        *:*:* | [0-9]*.[0-9]*.[0-9]*.[0-9]*) s="IP:$s" ;;
        *) s="DNS:$s" ;;
    esac
    [[ "$s" =~ ^(DNS|IP):[A-Za-z0-9.:*_-]+$ ]] || die "bad subjectAltName '$s'"
    alt="$alt,$s"
done

umask 077
mkdir -p "$out"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

key() { # key FILE: a new EC P-256 key, PKCS#8 PEM ("BEGIN PRIVATE KEY")
    openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null
}
serial() { # a random positive 127-bit serial number
    echo "0x$(openssl rand -hex 16 | sed 's/^./7/')"
}

if [ "$force" = 1 ] || [ ! -s "$out/ca.pem" ] || [ ! -s "$out/ca.key" ]; then
    key "$out/ca.key"
    cat >"$tmp/ca.ext" <<EOF
[req]
distinguished_name = dn
prompt = no
x509_extensions = v3_ca
[dn]
O = muster
CN = muster CA
[v3_ca]
basicConstraints = critical, CA:TRUE, pathlen:0
keyUsage = critical, keyCertSign, cRLSign
subjectKeyIdentifier = hash
EOF
    openssl req -new -x509 -config "$tmp/ca.ext" -key "$out/ca.key" -sha256 \
        -days "$ca_days" -set_serial "$(serial)" -out "$out/ca.pem"
    echo "CA:       $out/ca.pem (key $out/ca.key)"
    force=1 # a new CA: every identity asked for is reissued
else
    echo "CA:       $out/ca.pem (kept)"
fi

for id in "${ids[@]}"; do
    if [ "$force" = 0 ] && [ -s "$out/$id.pem" ] && [ -s "$out/$id.key" ]; then
        echo "identity: $out/$id.pem (kept)"
        continue
    fi
    key "$out/$id.key"
    cat >"$tmp/$id.ext" <<EOF
[req]
distinguished_name = dn
prompt = no
[dn]
O = muster
CN = $id
[v3_leaf]
basicConstraints = critical, CA:FALSE
keyUsage = critical, digitalSignature
extendedKeyUsage = serverAuth, clientAuth
subjectAltName = $alt,DNS:$id
subjectKeyIdentifier = hash
authorityKeyIdentifier = keyid
EOF
    openssl req -new -config "$tmp/$id.ext" -key "$out/$id.key" -out "$tmp/$id.csr"
    openssl x509 -req -in "$tmp/$id.csr" -CA "$out/ca.pem" -CAkey "$out/ca.key" \
        -set_serial "$(serial)" -days "$days" -sha256 \
        -extfile "$tmp/$id.ext" -extensions v3_leaf -out "$out/$id.pem" 2>/dev/null
    openssl verify -CAfile "$out/ca.pem" -purpose sslserver "$out/$id.pem" >/dev/null
    openssl verify -CAfile "$out/ca.pem" -purpose sslclient "$out/$id.pem" >/dev/null
    echo "identity: $out/$id.pem (CN=$id, $alt,DNS:$id)"
done
# Certificates are public; keys stay readable by their owner only (umask above).
chmod 644 "$out"/*.pem

# Passwords: 32 characters of [A-Za-z0-9] from OpenSSL's generator, kept unless --force;
# then the dictionary from every password file.
for id in "${ids[@]}"; do
    if [ "$force" = 0 ] && [ -s "$out/$id.password" ]; then
        continue
    fi
    pw=""
    while [ ${#pw} -lt 32 ]; do
        pw="$pw$(openssl rand -base64 48 | tr -dc 'A-Za-z0-9')"
    done
    printf '%s\n' "${pw:0:32}" >"$out/$id.password"
    chmod 600 "$out/$id.password"
    echo "password: $out/$id.password"
done
: >"$out/credentials.txt"
chmod 600 "$out/credentials.txt"
for f in "$out"/*.password; do
    printf '%s:%s\n' "$(basename "$f" .password)" "$(head -n1 "$f")"
done | sort >"$out/credentials.txt"
echo "dictionary: $out/credentials.txt"
