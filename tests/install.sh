#!/bin/sh
# tests/install.sh - make install and make uninstall into a temporary
# DESTDIR: every file in place; examples/arrays.c built against the
# installed header and library by pkg-config's flags, and run; the man page
# free of groff warnings and naming exactly --help's options (and qmcrad
# diff's); uninstall leaving nothing. Prints "install: ..." lines; exits 1
# on a failure. Without pkg-config or groff, that check says it did not run.
set -u
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
bad=0
ok() { echo "install: $1"; }
no() { echo "install: FAIL: $1"; bad=1; }
prefix=/usr/local
dest="$tmp/root"
make -s install DESTDIR="$dest" PREFIX=$prefix > "$tmp/log" 2>&1 || no "make install: $(cat "$tmp/log")"
for f in bin/qmcrad include/qmcrad.h lib/libqmcrad.a lib/pkgconfig/qmcrad.pc share/man/man1/qmcrad.1; do
    [ -s "$dest$prefix/$f" ] || no "$f not installed"
done
"$dest$prefix/bin/qmcrad" --version | grep -q '^qmcrad ' && ok "bin/qmcrad runs" || no "bin/qmcrad"
if command -v pkg-config > /dev/null 2>&1; then
    flags=$(PKG_CONFIG_SYSROOT_DIR="$dest" PKG_CONFIG_PATH="$dest$prefix/lib/pkgconfig" \
            pkg-config --cflags --libs --static qmcrad)
    if ${CC:-cc} -std=c11 -o "$tmp/arrays" examples/arrays.c $flags 2> "$tmp/cc" &&
       "$tmp/arrays" > "$tmp/out" 2>&1; then
        ok "examples/arrays.c built with pkg-config ($flags) and run: $(tail -1 "$tmp/out")"
    else
        no "examples/arrays.c against the installed library: $(cat "$tmp/cc" "$tmp/out" 2>/dev/null)"
    fi
else
    echo "install: no pkg-config here: the pkg-config build did not run"
fi
if command -v groff > /dev/null 2>&1; then
    warn=$(groff -man -ww -z qmcrad.1 2>&1)
    [ -z "$warn" ] && ok "groff -man -ww -z qmcrad.1: no warning" || no "groff: $warn"
else
    echo "install: no groff here: the man page's roff was not checked"
fi
# The man page's options against --help's: those of qmcrad's options
# section, then qmcrad diff's.
man_opts() {  # the .B/.BI items after .TP between the two headings
    awk -v from="$1" -v to="$2" '$0 ~ from {on = 1; next} $0 ~ to {on = 0}
        on && prev == ".TP" && /^\.BI? / {print $2} {prev = $0}' qmcrad.1 |
        sed 's/\\-/-/g' | sort -u
}
help_opts() { awk '/^  -/ {print $1}' | sort -u; }
./qmcrad --help | help_opts > "$tmp/help"
man_opts '^\.SH OPTIONS' '^\.SS qmcrad diff' > "$tmp/man"
if cmp -s "$tmp/help" "$tmp/man"; then
    ok "the man page's options are --help's ($(wc -l < "$tmp/help"))"
else
    no "man page and --help differ: $(diff "$tmp/help" "$tmp/man" | tr '\n' ' ')"
fi
printf -- '--alpha\n--sigma\n--tol\n' | sort > "$tmp/want"
./qmcrad diff --help | head -1 | grep -o -- '--[a-z]*' | sort -u > "$tmp/dhelp"
man_opts '^\.SS qmcrad diff' '^\.SH EXIT' > "$tmp/man"
if cmp -s "$tmp/want" "$tmp/man" && cmp -s "$tmp/want" "$tmp/dhelp"; then
    ok "qmcrad diff's options in the man page are diff --help's"
else
    no "qmcrad diff's options: help $(tr '\n' ' ' < "$tmp/dhelp"), man $(tr '\n' ' ' < "$tmp/man")"
fi
for s in 0 1 2; do
    grep -A1 '^\.TP' qmcrad.1 | grep -q "^\.B $s\$" || no "exit status $s not in the man page"
done
make -s uninstall DESTDIR="$dest" PREFIX=$prefix > "$tmp/log" 2>&1 || no "make uninstall"
left=$(find "$dest" -type f | wc -l)
[ "$left" = 0 ] && ok "make uninstall removes every file" || no "$left files left: $(find "$dest" -type f)"
exit $bad
