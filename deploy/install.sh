#!/bin/sh
# Install (or --uninstall) evoguard on a companion computer. Idempotent: run it again to
# upgrade the code; your /etc/evoguard/evoguard.toml and signing key are never overwritten.
#
#   sudo deploy/install.sh                 # venv in /opt/evoguard/venv, unit, config, user
#   sudo deploy/install.sh --uninstall     # remove unit and venv (config and logs are kept)
#   deploy/install.sh --root DIR           # everything under DIR (tests); no user created,
#                                          # no systemctl, ownership left to the caller
# Options: --python PY (python >= 3.11 that builds the venv), --pip-args "ARGS" (extra pip
# arguments, e.g. --no-deps or --find-links DIR), --src DIR (the source tree; default: ours).
set -eu

ROOT=""
PYTHON="${PYTHON:-python3}"
PIP_ARGS=""
UNINSTALL=0
SRC="$(cd "$(dirname "$0")/.." && pwd)"
SERVICE_USER=evoguard

while [ $# -gt 0 ]; do
    case "$1" in
        --root) ROOT="${2:?--root needs a directory}"; shift 2 ;;
        --python) PYTHON="${2:?--python needs an interpreter}"; shift 2 ;;
        --pip-args) PIP_ARGS="${2?--pip-args needs a value}"; shift 2 ;;
        --src) SRC="${2:?--src needs a directory}"; shift 2 ;;
        --uninstall) UNINSTALL=1; shift ;;
        -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
        *) echo "install.sh: unknown option: $1" >&2; exit 2 ;;
    esac
done

case "$ROOT" in ""|/*) ;; *) ROOT="$(pwd)/$ROOT" ;; esac
OPT="$ROOT/opt/evoguard"
ETC="$ROOT/etc/evoguard"
UNIT_DIR="$ROOT/etc/systemd/system"
STATE="$ROOT/var/lib/evoguard"

say() { echo "install.sh: $*"; }
real_system() { [ -z "$ROOT" ]; }

if [ "$UNINSTALL" = 1 ]; then
    if real_system && command -v systemctl >/dev/null 2>&1; then
        systemctl disable --now evoguard.service 2>/dev/null || true
    fi
    rm -f "$UNIT_DIR/evoguard.service"
    rm -rf "$OPT"
    if real_system && command -v systemctl >/dev/null 2>&1; then
        systemctl daemon-reload || true
    fi
    say "removed the unit and $OPT; kept $ETC (config, key) and $STATE (logs)"
    exit 0
fi

# 1. The service user: system account, no home, no shell. Only on the real system.
if real_system; then
    if ! getent passwd "$SERVICE_USER" >/dev/null; then
        useradd --system --user-group --no-create-home --home-dir /var/lib/evoguard \
            --shell /usr/sbin/nologin "$SERVICE_USER"
        say "created user $SERVICE_USER"
    fi
    if getent group dialout >/dev/null; then
        usermod -a -G dialout "$SERVICE_USER"
    fi
else
    say "--root: not creating user $SERVICE_USER"
fi

# 2. The venv and the code (re-running upgrades in place).
mkdir -p "$OPT" "$OPT/share"
if [ ! -x "$OPT/venv/bin/python" ]; then
    "$PYTHON" -m venv "$OPT/venv"
fi
# shellcheck disable=SC2086 # PIP_ARGS is a list of words on purpose
"$OPT/venv/bin/python" -m pip install --quiet --disable-pip-version-check $PIP_ARGS "$SRC"
cp "$SRC/docs/operations.md" "$OPT/share/operations.md"

# 3. Config: install the commented defaults once; an existing file is the user's.
mkdir -p "$ETC"
if [ ! -e "$ETC/evoguard.toml" ]; then
    install -m 0640 "$SRC/deploy/evoguard.toml" "$ETC/evoguard.toml"
    say "installed $ETC/evoguard.toml"
else
    install -m 0640 "$SRC/deploy/evoguard.toml" "$ETC/evoguard.toml.dist"
    say "kept $ETC/evoguard.toml (new defaults in evoguard.toml.dist)"
fi
mkdir -p "$STATE"
chmod 0750 "$ETC" "$STATE"

# 3b. Compile evo's detection kernels once, into the cache the unit points numba at
# (NUMBA_CACHE_DIR), so the first start loads them instead of compiling (~15 s on a PC, longer
# on a Pi). Best effort: if it fails, the service compiles them at its first start.
if NUMBA_CACHE_DIR="$STATE/numba-cache" "$OPT/venv/bin/python" -c \
        "from evo import kernels; kernels.warm_up(); assert kernels.AVAILABLE, kernels.WHY_NOT" \
        >/dev/null 2>&1; then
    say "compiled evo kernels into $STATE/numba-cache"
else
    say "did not precompile evo kernels (the service compiles them at its first start)"
fi

# 4. The unit.
mkdir -p "$UNIT_DIR"
install -m 0644 "$SRC/deploy/evoguard.service" "$UNIT_DIR/evoguard.service"

if real_system; then
    chown -R root:"$SERVICE_USER" "$ETC"
    chown -R "$SERVICE_USER":"$SERVICE_USER" "$STATE"
    if command -v systemctl >/dev/null 2>&1 && [ -d /run/systemd/system ]; then
        systemctl daemon-reload
        systemctl enable evoguard.service
        say "enabled evoguard.service (start: systemctl start --no-block evoguard)"
    fi
fi
say "installed into ${ROOT:-/}"
