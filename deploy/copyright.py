#!/usr/bin/env python3
"""The DEP-5 copyright file of the margbus package: margbus itself, and every crate linked into
/usr/bin/margbus (the normal dependencies of the `margbus` package for the target, proc-macros
left out: they run at build time and are not in the binary), each with its authors and
license, from `cargo metadata` (offline; the lock file fixes the versions).

    deploy/copyright.py TARGET_TRIPLE > copyright
"""
import json, subprocess, sys

triple = sys.argv[1] if len(sys.argv) > 1 else "x86_64-unknown-linux-gnu"
meta = json.loads(subprocess.run(
    ["cargo", "metadata", "--format-version", "1", "--offline", "--filter-platform", triple],
    check=True, capture_output=True, text=True).stdout)
pkgs = {p["id"]: p for p in meta["packages"]}
nodes = {n["id"]: n for n in meta["resolve"]["nodes"]}
root = next(p["id"] for p in meta["packages"] if p["name"] == "margbus")
ours = {p["id"] for p in meta["packages"] if p["source"] is None}
seen, todo = set(), [root]
while todo:
    i = todo.pop()
    if i in seen:
        continue
    seen.add(i)
    for d in nodes[i]["deps"]:
        if not any(k["kind"] is None for k in d["dep_kinds"]):
            continue
        if any("proc-macro" in t["kind"] for t in pkgs[d["pkg"]]["targets"]):
            continue
        todo.append(d["pkg"])

# one license per crate, as the package takes it: where a crate offers a choice, the first
# of these that it offers
PREFERRED = ["MIT", "Apache-2.0", "BSD-3-Clause", "0BSD", "Zlib", "Unlicense"]


def choose(expr):
    offered = {t.strip("() ") for t in expr.replace("/", " OR ").split(" OR ")}
    for lic in PREFERRED:
        if lic in offered:
            return lic
    sys.exit(f"copyright.py: no known license in `{expr}`: add its text")


TEXTS = {
    "MIT": """Permission is hereby granted, free of charge, to any person obtaining a copy
of this software and associated documentation files (the "Software"), to deal
in the Software without restriction, including without limitation the rights
to use, copy, modify, merge, publish, distribute, sublicense, and/or sell
copies of the Software, and to permit persons to whom the Software is
furnished to do so, subject to the following conditions:
.
The above copyright notice and this permission notice shall be included in all
copies or substantial portions of the Software.
.
THE SOFTWARE IS PROVIDED "AS IS", WITHOUT WARRANTY OF ANY KIND, EXPRESS OR
IMPLIED, INCLUDING BUT NOT LIMITED TO THE WARRANTIES OF MERCHANTABILITY,
FITNESS FOR A PARTICULAR PURPOSE AND NONINFRINGEMENT. IN NO EVENT SHALL THE
AUTHORS OR COPYRIGHT HOLDERS BE LIABLE FOR ANY CLAIM, DAMAGES OR OTHER
LIABILITY, WHETHER IN AN ACTION OF CONTRACT, TORT OR OTHERWISE, ARISING FROM,
OUT OF OR IN CONNECTION WITH THE SOFTWARE OR THE USE OR OTHER DEALINGS IN THE
SOFTWARE.""",
    "Apache-2.0": """On Debian systems, the complete text of the Apache License, Version 2.0 can be
found in "/usr/share/common-licenses/Apache-2.0".""",
    "BSD-3-Clause": """Redistribution and use in source and binary forms, with or without
modification, are permitted provided that the following conditions are met:
.
1. Redistributions of source code must retain the above copyright notice, this
list of conditions and the following disclaimer.
.
2. Redistributions in binary form must reproduce the above copyright notice,
this list of conditions and the following disclaimer in the documentation
and/or other materials provided with the distribution.
.
3. Neither the name of the copyright holder nor the names of its contributors
may be used to endorse or promote products derived from this software without
specific prior written permission.
.
THIS SOFTWARE IS PROVIDED BY THE COPYRIGHT HOLDERS AND CONTRIBUTORS "AS IS"
AND ANY EXPRESS OR IMPLIED WARRANTIES, INCLUDING, BUT NOT LIMITED TO, THE
IMPLIED WARRANTIES OF MERCHANTABILITY AND FITNESS FOR A PARTICULAR PURPOSE ARE
DISCLAIMED. IN NO EVENT SHALL THE COPYRIGHT HOLDER OR CONTRIBUTORS BE LIABLE
FOR ANY DIRECT, INDIRECT, INCIDENTAL, SPECIAL, EXEMPLARY, OR CONSEQUENTIAL
DAMAGES (INCLUDING, BUT NOT LIMITED TO, PROCUREMENT OF SUBSTITUTE GOODS OR
SERVICES; LOSS OF USE, DATA, OR PROFITS; OR BUSINESS INTERRUPTION) HOWEVER
CAUSED AND ON ANY THEORY OF LIABILITY, WHETHER IN CONTRACT, STRICT LIABILITY,
OR TORT (INCLUDING NEGLIGENCE OR OTHERWISE) ARISING IN ANY WAY OUT OF THE USE
OF THIS SOFTWARE, EVEN IF ADVISED OF THE POSSIBILITY OF SUCH DAMAGE.""",
    "0BSD": """Permission to use, copy, modify, and/or distribute this software for any
purpose with or without fee is hereby granted.
.
THE SOFTWARE IS PROVIDED "AS IS" AND THE AUTHOR DISCLAIMS ALL WARRANTIES WITH
REGARD TO THIS SOFTWARE INCLUDING ALL IMPLIED WARRANTIES OF MERCHANTABILITY
AND FITNESS. IN NO EVENT SHALL THE AUTHOR BE LIABLE FOR ANY SPECIAL, DIRECT,
INDIRECT, OR CONSEQUENTIAL DAMAGES OR ANY DAMAGES WHATSOEVER RESULTING FROM
LOSS OF USE, DATA OR PROFITS, WHETHER IN AN ACTION OF CONTRACT, NEGLIGENCE OR
OTHER TORTIOUS ACTION, ARISING OUT OF OR IN CONNECTION WITH THE USE OR
PERFORMANCE OF THIS SOFTWARE.""",
}

crates = sorted((pkgs[i] for i in seen if i not in ours), key=lambda p: (p["name"], p["version"]))
used = {"MIT", "Apache-2.0"}  # margbus's own: MIT OR Apache-2.0
out = [
    "Format: https://www.debian.org/doc/packaging-manuals/copyright-format/1.0/",
    "Upstream-Name: margbus",
    "Comment: /usr/bin/margbus is one statically linked Rust program: margbus's own crates",
    " and the crates below. Each is listed with its version, its authors as its Cargo.toml",
    " names them, and the license taken where it offers a choice (the crate's own terms in",
    " brackets).",
    " .",
]
for p in crates:
    lic = choose(p["license"] or "")
    used.add(lic)
    authors = ", ".join(p["authors"]) or "its authors"
    out.append(f" {p['name']} {p['version']}: {lic} ({p['license']}); {authors}")
out += ["", "Files: *", "Copyright: 2026 the margbus developers", "License: MIT or Apache-2.0"]
for lic in PREFERRED:
    if lic in used:
        if lic not in TEXTS:
            sys.exit(f"copyright.py: no text for {lic}")
        out += ["", f"License: {lic}"] + [" " + l if l else " ." for l in TEXTS[lic].split("\n")]
print("\n".join(out))
