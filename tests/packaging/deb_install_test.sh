#!/usr/bin/env bash
# Installs the imu-fusiond Debian package into a throwaway root and checks that it lands as the
# service needs: files where the unit looks for them, the config as a conffile, the system user
# and its groups (systemd-sysusers in the root), the state and runtime directories
# (systemd-tmpfiles in the root), the unit enabled and nothing started. Then upgrade keeps an
# edited conffile and a disabled unit, remove keeps the conffile, purge removes it.
#
#   deb_install_test.sh --source-dir SRC (--deb FILE | --build-dir BUILD [--cpack CPACK])
#
# With --build-dir the package is made first (cpack into a scratch folder). The root is an empty
# dpkg database; dpkg runs the maintainer scripts outside it with DPKG_ROOT set
# (--force-script-chrootless), as when an image is assembled. Exit 77 = skipped (not root, or
# no dpkg/systemd tools), which ctest reports as skipped.
set -euo pipefail

src="" deb="" build="" cpack="cpack"
while (($#)); do
  case "$1" in
    --source-dir) src="$2"; shift 2 ;;
    --deb) deb="$2"; shift 2 ;;
    --build-dir) build="$2"; shift 2 ;;
    --cpack) cpack="$2"; shift 2 ;;
    *) echo "usage: $0 --source-dir SRC (--deb FILE | --build-dir BUILD [--cpack CPACK])" >&2; exit 2 ;;
  esac
done
[[ -n "$src" && ( -n "$deb" || -n "$build" ) ]] || { echo "$0: --source-dir and --deb or --build-dir needed" >&2; exit 2; }

if [[ $EUID -ne 0 ]]; then echo "SKIP: dpkg --root needs root"; exit 77; fi
for tool in dpkg dpkg-deb dpkg-query systemd-sysusers systemd-tmpfiles systemctl deb-systemd-helper readelf; do
  command -v "$tool" >/dev/null || { echo "SKIP: $tool not installed"; exit 77; }
done

work="$(mktemp -d "${TMPDIR:-/tmp}/imu-deb-test.XXXXXX")"
trap 'rm -rf "$work"' EXIT
failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }
pass() { echo "ok: $*"; }
check() {  # check DESCRIPTION COMMAND...
  local what="$1"; shift
  if "$@"; then pass "$what"; else fail "$what"; fi
}

# ---- the package -----------------------------------------------------------------------------
if [[ -z "$deb" ]]; then
  start=$(date +%s)
  "$cpack" -G DEB --config "$build/CPackConfig.cmake" -B "$work/pkg" >"$work/cpack.log" 2>&1 ||
    { cat "$work/cpack.log"; echo "FAIL: cpack"; exit 1; }
  deb="$(ls "$work"/pkg/imu-fusiond_*.deb)"
  echo "made $(basename "$deb") in $(($(date +%s) - start)) s"
fi
[[ -f "$deb" ]] || { echo "FAIL: no package $deb"; exit 1; }
arch="$(dpkg-deb -f "$deb" Architecture)"
version="$(dpkg-deb -f "$deb" Version)"
check "file name is imu-fusiond_VERSION_ARCH.deb" test "$(basename "$deb")" = "imu-fusiond_${version}_${arch}.deb"
check "package is for this machine ($arch)" test "$arch" = "$(dpkg --print-architecture)"

# Depends must name the package of every library the binaries load (dpkg-shlibdeps' job), or
# a name that package provides (libspdlog1.10 provides the libspdlog1.10-fmt9 its shlibs name).
depends="$(dpkg-deb -f "$deb" Depends)"
echo "Depends: $depends"
mkdir -p "$work/x"
dpkg-deb -x "$deb" "$work/x"
named_in_depends() {  # exact package names of the alternatives, versions left out
  tr ',|' '\n\n' <<<"$depends" | awk '{print $1}' | grep -qxF -- "$1"
}
bin="usr/sbin/imu-fusiond and usr/bin/imuctl"
for soname in $(readelf -d "$work/x/usr/sbin/imu-fusiond" "$work/x/usr/bin/imuctl" |
              sed -n 's/.*(NEEDED).*\[\(.*\)\].*/\1/p' | sort -u); do
  path="$(ldconfig -p | awk -v s="$soname" '$1 == s && /x86-64/ {print $NF}' | awk 'NR == 1')"
  [[ -n "$path" ]] || { fail "$bin need $soname, which this machine lacks"; continue; }
  # dpkg knows each file under one spelling: /lib/... or /usr/lib/... (merged /usr).
  owner=""
  for p in "$path" "$(readlink -f "$path")" "/usr$path" "${path#/usr}"; do
    owner="$(dpkg -S "$p" 2>/dev/null | awk -F: 'NR == 1 {print $1}')" || true
    [[ -n "$owner" ]] && break
  done
  [[ -n "$owner" ]] || { fail "$bin need $soname, which no installed package owns"; continue; }
  provides="$(dpkg-query -W -f='${Provides}' "$owner:amd64" 2>/dev/null | tr ',' '\n' | awk '{print $1}')"
  ok=0
  for name in "$owner" $provides; do named_in_depends "$name" && ok=1; done
  ((ok)) || fail "$bin need $soname from $owner, which Depends does not name"
done
check "Depends names systemd-sysusers' provider" grep -q "systemd | systemd-standalone-sysusers" <<<"$depends"
check "Depends names libc6 with a version" grep -Eq "libc6 \(>= [0-9]" <<<"$depends"
check "conffiles lists the config" \
  bash -c "dpkg-deb --ctrl-tarfile '$deb' | tar -xO ./conffiles | grep -qx /etc/imu-fusion/imu-fusiond.yaml"
check "no build-tree RUNPATH in the binaries" \
  bash -c "! readelf -d '$work/x/usr/sbin/imu-fusiond' '$work/x/usr/bin/imuctl' | grep -Eq 'RPATH|RUNPATH'"

# ---- install into an empty root ----------------------------------------------------------------
root="$work/root"
mkdir -p "$root/var/lib/dpkg/info" "$root/var/lib/dpkg/updates" "$root/etc"
: >"$root/var/lib/dpkg/status"
# Stand-ins for what would start or reload services: they record any call. The maintainer
# scripts must not start anything when installing into another root.
shims="$work/shims"
mkdir -p "$shims"
for tool in systemctl deb-systemd-invoke invoke-rc.d; do
  printf '#!/bin/sh\necho "%s $*" >>"%s/service-calls"\n' "$tool" "$work" >"$shims/$tool"
  chmod +x "$shims/$tool"
done
dpkg_root() {
  PATH="$shims:$PATH" dpkg --root="$root" --force-script-chrootless --force-depends \
    --log="$work/dpkg.log" "$@" >>"$work/dpkg.out" 2>&1
}
host_users="$(cat /etc/passwd /etc/group | md5sum)"
if ! dpkg_root -i "$deb"; then cat "$work/dpkg.out"; echo "FAIL: dpkg -i"; exit 1; fi
check "dpkg has it installed" \
  test "$(dpkg-query --admindir="$root/var/lib/dpkg" -W -f='${Status}' imu-fusiond)" = "install ok installed"

# Files, where the unit and systemd look for them.
exec_start="$(sed -n 's/^ExecStart=\([^ ]*\).*/\1/p' "$src/systemd/imu-fusiond.service")"
config_arg="$(sed -n 's/^ExecStart=.*--config \([^ ]*\).*/\1/p' "$src/systemd/imu-fusiond.service")"
check "ExecStart's program $exec_start is installed and executable" test -x "$root$exec_start"
check "ExecStart's config $config_arg is the default config" cmp -s "$root$config_arg" "$src/config/imu-fusiond.yaml"
check "imuctl in /usr/bin" test -x "$root/usr/bin/imuctl"
check "imu-fusiond(8) is the source page, compressed" \
  bash -c "gzip -dc '$root/usr/share/man/man8/imu-fusiond.8.gz' | cmp -s - '$src/daemon/imu-fusiond.8'"
check "imuctl(1) is the source page, compressed" \
  bash -c "gzip -dc '$root/usr/share/man/man1/imuctl.1.gz' | cmp -s - '$src/tools/imuctl/imuctl.1'"
check "unit in /lib/systemd/system" cmp -s "$root/lib/systemd/system/imu-fusiond.service" "$src/systemd/imu-fusiond.service"
check "sysusers.d entry" cmp -s "$root/usr/lib/sysusers.d/imu-fusiond.conf" "$src/systemd/imu-fusiond.sysusers"
check "tmpfiles.d entry" cmp -s "$root/usr/lib/tmpfiles.d/imu-fusiond.conf" "$src/systemd/imu-fusiond.tmpfiles"
for doc in copyright changelog.gz configuration.md; do
  check "doc $doc" test -s "$root/usr/share/doc/imu-fusiond/$doc"
done
check "the copyright file names the license of LICENSE (Apache-2.0)" \
  bash -c "grep -qx 'License: Apache-2.0' '$root/usr/share/doc/imu-fusiond/copyright' &&
           grep -q 'Apache License' '$src/LICENSE' && grep -q 'Version 2.0' '$src/LICENSE'"
check "the config is a registered conffile" \
  bash -c "dpkg-query --admindir='$root/var/lib/dpkg' -W -f='\${Conffiles}' imu-fusiond | grep -q '/etc/imu-fusion/imu-fusiond.yaml [0-9a-f]\{32\}'"
check "the installed daemon accepts the installed config" \
  "$root$exec_start" --check-config "$root$config_arg"

# The user and groups, made by systemd-sysusers inside the root.
passwd_line="$(grep '^imu-fusion:' "$root/etc/passwd" || true)"
check "user imu-fusion exists in the root" test -n "$passwd_line"
IFS=: read -r _ _ uid gid _ home shell <<<"$passwd_line"
check "imu-fusion is a system user (uid $uid < 1000)" test "${uid:-1000}" -lt 1000
check "imu-fusion's home is the state directory" test "$home" = /var/lib/imu-fusion
check "imu-fusion cannot log in ($shell)" bash -c "[[ '$shell' == */nologin ]]"
check "imu-fusion's primary group is imu-fusion" test "$(awk -F: -v g="$gid" '$3 == g {print $1}' "$root/etc/group")" = imu-fusion
for group in i2c gpio; do
  check "imu-fusion is in group $group" \
    bash -c "awk -F: '\$1 == \"$group\" {print \$4}' '$root/etc/group' | tr , '\n' | grep -qx imu-fusion"
done
check "the host's own user database is untouched" test "$(cat /etc/passwd /etc/group | md5sum)" = "$host_users"

# The directories, made by systemd-tmpfiles inside the root, owned by the new user.
for dir in /var/lib/imu-fusion /run/imu-fusion; do
  check "$dir is 0750 imu-fusion:imu-fusion" \
    test "$(stat -c '%a %u %g' "$root$dir" 2>/dev/null)" = "750 $uid $gid"
done

# Enabled (the multi-user.target.wants link of [Install]), and nothing started or reloaded.
wants="$root/etc/systemd/system/multi-user.target.wants/imu-fusiond.service"
check "unit enabled for multi-user.target" test "$(readlink "$wants")" = /lib/systemd/system/imu-fusiond.service
check "nothing started or reloaded on install" test ! -s "$work/service-calls"

# ---- upgrade (reinstall): the administrator's edits and choices stay -------------------------
echo "# edited on the vehicle" >>"$root/etc/imu-fusion/imu-fusiond.yaml"
systemctl --root="$root" --quiet disable imu-fusiond.service  # as the administrator would
if ! dpkg_root -i "$deb"; then cat "$work/dpkg.out"; echo "FAIL: dpkg -i (upgrade)"; exit 1; fi
check "upgrade keeps the edited conffile" grep -q "edited on the vehicle" "$root/etc/imu-fusion/imu-fusiond.yaml"
check "upgrade keeps the unit disabled" test ! -e "$wants" -a ! -L "$wants"
check "nothing started or restarted on upgrade" test ! -s "$work/service-calls"
systemctl --root="$root" --quiet enable imu-fusiond.service

# ---- remove, then purge ----------------------------------------------------------------------
dpkg_root -r imu-fusiond || { cat "$work/dpkg.out"; fail "dpkg -r"; }
check "remove deletes the daemon" test ! -e "$root/usr/sbin/imu-fusiond"
check "remove keeps the conffile" test -f "$root/etc/imu-fusion/imu-fusiond.yaml"
check "remove keeps the state directory" test -d "$root/var/lib/imu-fusion"
dpkg_root --purge imu-fusiond || { cat "$work/dpkg.out"; fail "dpkg --purge"; }
check "purge deletes the conffile" test ! -e "$root/etc/imu-fusion/imu-fusiond.yaml"
check "purge deletes the state directory" test ! -e "$root/var/lib/imu-fusion"
check "purge removes the enablement" test ! -e "$wants" -a ! -L "$wants"
check "purge leaves the user (Debian keeps system users)" grep -q '^imu-fusion:' "$root/etc/passwd"
check "nothing stopped or reloaded on remove/purge" test ! -s "$work/service-calls"

if ((failures)); then
  echo "--- dpkg output"; cat "$work/dpkg.out"
  [[ -s "$work/service-calls" ]] && { echo "--- service calls"; cat "$work/service-calls"; }
  echo "$failures check(s) failed"
  exit 1
fi
echo "all package checks passed"
