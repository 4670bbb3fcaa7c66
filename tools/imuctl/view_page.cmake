# Turns the view page into C++ at build time: cmake -DINPUT=page.html -DOUTPUT=page.inc -P this.
# OUTPUT holds the file's bytes as a comma-separated list of hex numbers followed by a
# terminating 0, for an `unsigned char[]` initialiser (no quoting, whatever the page holds).
file(READ "${INPUT}" hex HEX)
string(REGEX REPLACE "([0-9a-f][0-9a-f])" "0x\\1," bytes "${hex}")
# One line per 32 bytes (each "0xNN," is 5 characters), so that compiler messages stay short.
string(REGEX REPLACE "((0x..,){32})" "\\1\n" bytes "${bytes}")
file(WRITE "${OUTPUT}.tmp" "${bytes}0x00\n")
file(RENAME "${OUTPUT}.tmp" "${OUTPUT}")
