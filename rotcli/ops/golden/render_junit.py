"""JUnit XML for a render batch (``--junit FILE``), the format GitLab, Jenkins and GitHub test reporters read.

One ``<testsuite name="rotcli render">`` with one ``<testcase>`` per picture
record (:mod:`rotcli.ops.golden.render_report`): ``classname`` is ``rotcli.render``,
``name`` is ``INPUT [VIEW]``, ``file`` the input. A ``fail`` or ``missing``
picture has a ``<failure>`` whose ``message`` is the record's one-line message
and whose text lists the comparison's numbers; an ``error`` has an
``<error type="InputError">``; a baseline written on CI (``ci-write``) is a
``<failure type="ci-write">``, or ``<skipped>`` with ``--allow-update-in-ci``
(never a plain pass); the record's warnings and messages go to ``<system-out>``.
No time stamp or host name, so the same run gives the same file.
"""

import xml.etree.ElementTree as ET

from rotcli.atomic import write_atomic
from rotcli.ops.golden.render_report import totals


def junit_tree(records, *, gl_renderer=None, rotcli_version=None):
    """The ``<testsuites>`` element of ``records``."""
    counts = totals(records)
    ci_failures = sum(1 for r in records if r["status"] == "ci-write" and r["exit_code"])
    failures = counts["failed"] + counts["missing"] + ci_failures
    skipped = counts["ci_writes"] - ci_failures
    seconds = f"{sum(r.get('seconds', 0.0) for r in records):.3f}"
    attributes = {
        "name": "rotcli render",
        "tests": str(len(records)),
        "failures": str(failures),
        "errors": str(counts["errors"]),
        "skipped": str(skipped),
        "time": seconds,
    }
    root = ET.Element("testsuites", attributes)
    suite = ET.SubElement(root, "testsuite", attributes)
    properties = ET.SubElement(suite, "properties")
    for name, value in (("gl_renderer", gl_renderer), ("rotcli_version", rotcli_version)):
        if value:
            ET.SubElement(properties, "property", {"name": name, "value": str(value)})
    for record in records:
        case = ET.SubElement(
            suite,
            "testcase",
            {
                "classname": "rotcli.render",
                "name": f"{record['input']} [{record['view']}]",
                "file": record["input"],
                "time": f"{record.get('seconds', 0.0):.3f}",
            },
        )
        status = record["status"]
        if status in ("fail", "missing"):
            failure = ET.SubElement(case, "failure", {"message": record["message"], "type": status})
            failure.text = details(record)
        elif status == "error":
            error = ET.SubElement(case, "error", {"message": record["message"], "type": record["error"] or "error"})
            error.text = record["message"]
        elif status == "ci-write" and record["exit_code"]:
            failure = ET.SubElement(case, "failure", {"message": record["message"], "type": "ci-write"})
            failure.text = details(record)
        elif status == "ci-write":
            ET.SubElement(case, "skipped", {"message": record["message"]})
        output = [f"warning: {w}" for w in record.get("warnings", [])]
        if status in ("warn", "updated", "created", "ci-write"):
            output.append(record["message"])
        if output:
            ET.SubElement(case, "system-out").text = "\n".join(output)
        if record.get("renderer_change"):
            properties = ET.SubElement(case, "properties")
            ET.SubElement(
                properties, "property", {"name": "renderer_change", "value": record["renderer_change"]["message"]}
            )
        if record.get("hash"):
            found = case.find("properties")
            properties = ET.SubElement(case, "properties") if found is None else found
            for name in ("key", "state", "sha256", "expected"):
                value = record["hash"][name]
                ET.SubElement(properties, "property", {"name": f"hash_{name}", "value": str(value or "")})
    ET.indent(root)
    return root


def details(record):
    """The numbers of a record, one per line (the failure's text)."""
    lines = [f"image: {record['image']}", f"golden: {record['golden']}"]
    data = record.get("compare")
    if data and data.get("mean_error") is not None:
        psnr = "inf" if data["psnr"] is None else f"{data['psnr']:.2f} dB"
        lines += [
            (
                f"pixels over {data['fail_threshold']:g}: {data['pixels_over_fail']} "
                f"({data['percent_over_fail']:.4g}%, {data['fail_percent_allowed']:g}% allowed)"
            ),
            f"max error: {data['max_error']:.6g} at ({data['max_error_at'][0]}, {data['max_error_at'][1]})",
            f"mean error: {data['mean_error']:.6g}, RMS {data['rms_error']:.6g}, PSNR {psnr}",
        ]
    for key in ("diff", "triptych"):
        if record.get(key):
            lines.append(f"{key}: {record[key]}")
    return "\n".join(lines)


def write_junit(path, records, *, gl_renderer=None, rotcli_version=None):
    """Write the JUnit XML file atomically."""
    root = junit_tree(records, gl_renderer=gl_renderer, rotcli_version=rotcli_version)
    data = ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"
    write_atomic(path, data)
