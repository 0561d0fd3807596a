#!/usr/bin/env bash
# Installs the fitroom kiosk as a systemd service (run as root, from anywhere):
#
#   cargo build --release && sudo deploy/install.sh [--binary PATH] [--no-start]
#
#   /usr/local/bin/fitroom                  the binary (default: target/release/fitroom)
#   /etc/systemd/system/fitroom.service     the unit (deploy/fitroom.service)
#   /etc/tmpfiles.d/fitroom.conf            /tmp/iceoryx2 owned by fitroom (deploy/fitroom.tmpfiles)
#   /etc/fitroom/fitroom.toml               the configuration, copied once, never overwritten
#   /var/lib/fitroom/                       the output (parameters.jsonl), owned by fitroom
#   /usr/local/share/doc/fitroom/README.md  the unit's Documentation=
#   user and group `fitroom`                a system user without login or home of its own
#
# Then `systemctl enable fitroom` and (re)start it, unless --no-start. Running it again
# upgrades the binary and the unit and restarts the kiosk; the configuration is kept.
# DESTDIR=/some/dir stages every file below that directory instead, as root or not,
# without creating the user or touching systemd (tests/deploy_units.rs does that).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(dirname "$here")"
binary="$repo/target/release/fitroom"
start=1
while [ $# -gt 0 ]; do
    case "$1" in
        --binary) binary="${2:?--binary needs a path}"; shift 2 ;;
        --no-start) start=0; shift ;;
        -h|--help) awk 'NR > 1 && !/^#/ { exit } NR > 1 { sub(/^# ?/, ""); print }' "${BASH_SOURCE[0]}"; exit 0 ;;
        *) echo "install.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done

dest="${DESTDIR:-}"
staged=0
[ -n "$dest" ] && staged=1
if [ "$staged" = 0 ] && [ "$(id -u)" != 0 ]; then
    echo "install.sh: run as root (or set DESTDIR to stage the files)" >&2
    exit 1
fi
if [ ! -x "$binary" ]; then
    echo "install.sh: no binary at $binary: run \`cargo build --release\` first, or pass --binary" >&2
    exit 1
fi

# The user first, so that the directories can be given to it.
if [ "$staged" = 0 ] && ! getent passwd fitroom > /dev/null; then
    nologin="$(command -v nologin || echo /usr/sbin/nologin)"
    useradd --system --user-group --home-dir /var/lib/fitroom --no-create-home \
        --shell "$nologin" --comment "fitroom kiosk" fitroom
    echo "created the system user fitroom"
    # A real USB depth sensor may need a device group as well, e.g.:
    #   usermod -aG plugdev fitroom
fi
owner=()
[ "$staged" = 0 ] && owner=(-o fitroom -g fitroom)

install -d -m 0755 "$dest/usr/local/bin" "$dest/etc/systemd/system" "$dest/etc/tmpfiles.d" \
    "$dest/etc/fitroom" "$dest/usr/local/share/doc/fitroom"
install -d -m 0750 "${owner[@]}" "$dest/var/lib/fitroom"

# The binary: a new file renamed over the old one, so a running kiosk keeps its own.
install -m 0755 "$binary" "$dest/usr/local/bin/.fitroom.new"
mv -f "$dest/usr/local/bin/.fitroom.new" "$dest/usr/local/bin/fitroom"

config="$dest/etc/fitroom/fitroom.toml"
if [ -e "$config" ]; then
    echo "kept $config"
else
    install -m 0644 "$here/fitroom.toml" "$config"
    echo "installed $config (from deploy/fitroom.toml)"
fi
# A bad configuration fails here, naming the key, rather than in a restart loop.
"$dest/usr/local/bin/fitroom" config "$config" > /dev/null

install -m 0644 "$here/fitroom.service" "$dest/etc/systemd/system/fitroom.service"
install -m 0644 "$here/fitroom.tmpfiles" "$dest/etc/tmpfiles.d/fitroom.conf"
install -m 0644 "$repo/README.md" "$dest/usr/local/share/doc/fitroom/README.md"

if [ "$staged" = 1 ]; then
    echo "staged under $dest"
    exit 0
fi
if [ ! -d /run/systemd/system ]; then
    echo "installed; systemd is not running here: on the kiosk, \`systemctl enable --now fitroom\`"
    exit 0
fi
systemd-tmpfiles --create /etc/tmpfiles.d/fitroom.conf
systemctl daemon-reload
systemctl enable fitroom
if [ "$start" = 1 ]; then
    systemctl restart fitroom
    echo "fitroom started: systemctl status fitroom; journalctl -u fitroom -f"
else
    echo "installed and enabled; start it with \`systemctl start fitroom\`"
fi
