#!/usr/bin/env python3
"""The DEP-5 copyright file of a margbus package: margbus itself, and every crate linked into
its executables (the normal dependencies of the given cargo packages for the target,
proc-macros left out: they run at build time and are not in the binary), each with its
authors and license, from `cargo metadata` (offline; the lock file fixes the versions).

    deploy/copyright.py TARGET_TRIPLE [CARGO_PACKAGE...] > copyright   # default: margbus
"""
import json, subprocess, sys

triple = sys.argv[1] if len(sys.argv) > 1 else "x86_64-unknown-linux-gnu"
meta = json.loads(subprocess.run(
    ["cargo", "metadata", "--format-version", "1", "--offline", "--filter-platform", triple],
    check=True, capture_output=True, text=True).stdout)
pkgs = {p["id"]: p for p in meta["packages"]}
nodes = {n["id"]: n for n in meta["resolve"]["nodes"]}
roots = sys.argv[2:] or ["margbus"]
todo = [p["id"] for p in meta["packages"] if p["name"] in roots]
if len(todo) != len(roots):
    sys.exit(f"copyright.py: not all of {roots} are workspace packages")
ours = {p["id"] for p in meta["packages"] if p["source"] is None}
seen = set()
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
PREFERRED = ["MIT", "Apache-2.0", "BSD-3-Clause", "0BSD", "Zlib", "Unlicense", "MPL-2.0",
             "ISC", "BSD-2-Clause", "Unicode-3.0", "CDLA-Permissive-2.0"]


def choose(expr):
    """The licenses taken from an SPDX expression: one of each `OR`, all of an `AND`."""
    expr = expr.strip()
    if " AND " in expr:
        return [lic for part in expr.split(" AND ") for lic in choose(part.strip("() "))]
    offered = {t.strip("() ") for t in expr.replace("/", " OR ").split(" OR ")}
    for lic in PREFERRED:
        if lic in offered:
            return [lic]
    sys.exit(f"copyright.py: no known license in `{expr}`: add it to PREFERRED")


def crate_text(crates, lic):
    """A license without a text here, from the license file of the first crate under it that
    has one (the file whose name names it, or a crate's only one, if the crate has only
    this license)."""
    import os
    for p in crates:
        d = os.path.dirname(p["manifest_path"])
        files = sorted(f for f in os.listdir(d) if f.upper().startswith(("LICENSE", "COPYING")))
        token = lic.split("-")[0].upper()
        named = [f for f in files if token in f.upper()]
        only = files if len(files) == 1 and (p["license"] or "").strip() == lic else []
        for f in named or only:
            with open(os.path.join(d, f), encoding="utf-8") as fh:
                return fh.read().strip("\n")
    sys.exit(f"copyright.py: no text for {lic} in {[p['name'] for p in crates]}")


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
    "MPL-2.0": """On Debian systems, the complete text of the Mozilla Public License, Version 2.0 can
be found in "/usr/share/common-licenses/MPL-2.0".""",
}

crates = sorted((pkgs[i] for i in seen if i not in ours), key=lambda p: (p["name"], p["version"]))
used = {"MIT": [], "Apache-2.0": []}  # margbus's own: MIT OR Apache-2.0; license -> crates
out = [
    "Format: https://www.debian.org/doc/packaging-manuals/copyright-format/1.0/",
    "Upstream-Name: margbus",
    f"Comment: {', '.join('/usr/bin/' + r for r in roots)}: Rust, linking margbus's own crates",
    " and the crates below statically. Each is listed with its version, its authors as its Cargo.toml",
    " names them, and the license taken where it offers a choice (the crate's own terms in",
    " brackets).",
    " .",
]
for p in crates:
    lics = choose(p["license"] or "")
    for lic in lics:
        used.setdefault(lic, []).append(p)
    authors = ", ".join(p["authors"]) or "its authors"
    out.append(f" {p['name']} {p['version']}: {' and '.join(lics)} ({p['license']}); {authors}")
out += ["", "Files: *", "Copyright: 2026 the margbus developers", "License: MIT or Apache-2.0"]
for lic in PREFERRED:
    if lic in used:
        text = TEXTS.get(lic) or crate_text(used[lic], lic)
        out += ["", f"License: {lic}"] + [" " + l if l.strip() else " ." for l in text.split("\n")]
print("\n".join(out))
