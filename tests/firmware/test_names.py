"""The firmware's naming scheme (docs/firmware.md, "Names"): every function, type, enum tag and
global a header declares carries a prefix that header owns. Checked on the headers, which are
the interfaces: a name in one header with another module's prefix (or none) fails."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2] / "firmware"

# header -> the prefixes it owns: a declared name equals one of them or starts with it + "_"
OWNED = {
    "include/pdfs/app.h": ("pdfs_app", "g_pdfs_app"),
    "include/pdfs/cobs.h": ("pdfs_cobs",),
    "include/pdfs/commands.h": ("pdfs_cmd",),
    "include/pdfs/act_v1.h": (),  # generated (scripts/gen_act_v1_header.py): PDFS_ACT_V1_* macros only
    "include/pdfs/control.h": ("pdfs_ctl",),
    "include/pdfs/cpg.h": ("pdfs_cpg", "pdfs_gait"),  # the gait is the CPG's command
    "include/pdfs/crc.h": ("pdfs_crc16", "pdfs_crc32"),
    "include/pdfs/err.h": ("pdfs_err",),
    "include/pdfs/frame.h": ("pdfs_frame",),
    "include/pdfs/health.h": ("pdfs_health", "pdfs_msg_health", "pdfs_msg_encode_health", "pdfs_msg_decode_health"),
    "include/pdfs/ina219.h": ("pdfs_ina219",),
    "include/pdfs/link.h": ("pdfs_link",),
    "include/pdfs/mpu6050.h": ("pdfs_mpu6050",),
    "include/pdfs/obs.h": ("pdfs_obs",),
    "include/pdfs/params.h": ("pdfs_params",),
    "include/pdfs/policy.h": ("pdfs_policy",),
    "include/pdfs/policy_store.h": ("pdfs_policy_store",),
    "include/pdfs/proto.h": ("pdfs_msg",),
    "include/pdfs/retry.h": ("pdfs_retry",),
    "include/pdfs/servo.h": ("pdfs_servo",),
    "include/pdfs/sha256.h": ("pdfs_sha256",),
    "include/pdfs/sim_api.h": ("pdfs_sim",),
    "include/pdfs/version.h": (),
    "src/hal/hal.h": ("hal",),
    "src/core/control_internal.h": ("ctl",),
    "src/hal/sim/sim_clock.h": ("sim_clock", "g_sim_clock"),
    "src/hal/sim/sim_internal.h": ("sim_i2c", "sim_uart", "sim_flash", "emul_mpu6050", "emul_ina219", "g_sim",
                                   "pdfs_sim"),  # pdfs_sim_*: the seam's test-only hooks
    "src/hal/stm32f411/board.h": ("board",),
}

_DECLS = [
    re.compile(r"^(?:static[ \t]+inline[ \t]+|extern[ \t]+)?(?:const[ \t]+)?(?:struct[ \t]+|enum[ \t]+|unsigned[ \t]+)?"
               r"\w+[ \t*]+(\w+)[ \t]*\(", re.M),                                  # functions
    re.compile(r"^}[ \t]*(\w+)[ \t]*;", re.M),                                      # typedef struct/enum {...} name;
    re.compile(r"^typedef\b[^;{\n]*?\b(\w+)[ \t]*;", re.M),                          # one-line typedefs
    re.compile(r"^extern[ \t]+[^;(\n]*?\b(\w+)[ \t]*(?:\[[^\]\n]*\])?[ \t]*;", re.M),  # globals
    re.compile(r"^(?:typedef[ \t]+)?(?:enum|struct)[ \t]+(\w+)[ \t]*{", re.M),        # tags
]


def declared(path: Path) -> set[str]:
    text = path.read_text()
    return {name for rx in _DECLS for name in rx.findall(text)}


def _owned(name: str, prefixes) -> bool:
    return any(name == p or name.startswith(p + "_") for p in prefixes)


def test_every_header_is_in_the_table():
    headers = {str(p.relative_to(ROOT)) for p in (ROOT / "include/pdfs").glob("*.h")}
    assert headers <= set(OWNED), sorted(headers - set(OWNED))


def test_declared_names_carry_their_headers_prefix():
    wrong = []
    for rel, prefixes in OWNED.items():
        names = declared(ROOT / rel)
        assert names or not prefixes, f"nothing found in {rel}: the declaration patterns are stale"
        wrong += [f"{rel}: {n}" for n in sorted(names) if not _owned(n, prefixes)]
    assert not wrong, "names outside their header's prefixes (docs/firmware.md, Names):\n" + "\n".join(wrong)


def test_a_prefix_belongs_to_one_header():
    seen: dict[str, str] = {}
    for rel, prefixes in OWNED.items():
        for p in prefixes:
            if p == "pdfs_sim" and rel.endswith("sim_internal.h"):
                continue  # the seam's test-only hooks, beside it
            assert p not in seen, f"{p} is owned by {seen[p]} and {rel}"
            seen[p] = rel
