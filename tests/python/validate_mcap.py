#!/usr/bin/env python3
"""Validates an Updraft flight log with the reference MCAP reader.

Usage: validate_mcap.py FILE.mcap

Decodes every message of every channel as JSON and validates it against its channel's
JSON schema; checks the summary's message counts and the `updraft` and
`updraft.losses` metadata records. Prints one JSON object with per-topic counts on
stdout; exits 1 with the reasons on stderr if anything is wrong, 2 if the Python
modules are missing (`python3 -m pip install mcap jsonschema`).
"""

import json
import sys

try:
    import jsonschema
    from mcap.reader import make_reader
except ImportError as e:  # pragma: no cover - reported to the Rust test
    print(f"missing python module: {e.name} (python3 -m pip install mcap jsonschema)",
          file=sys.stderr)
    sys.exit(2)


def main(path):
    errors = []
    counts = {}
    validators = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            topic = channel.topic
            counts[topic] = counts.get(topic, 0) + 1
            if channel.message_encoding != "json":
                errors.append(f"{topic}: message encoding {channel.message_encoding!r}")
                continue
            if schema is None or schema.encoding != "jsonschema":
                errors.append(f"{topic}: schema encoding is not jsonschema")
                continue
            v = validators.get(channel.id)
            if v is None:
                s = json.loads(schema.data)
                cls = jsonschema.validators.validator_for(s)
                cls.check_schema(s)
                v = validators[channel.id] = cls(s)
            try:
                doc = json.loads(message.data)
            except ValueError as e:
                errors.append(f"{topic} at log time {message.log_time}: not JSON: {e}")
                continue
            problems = list(v.iter_errors(doc))
            if problems:
                errors.append(f"{topic} at log time {message.log_time}: {problems[0].message}")
            if doc.get("header", {}).get("sim_time_ns") != message.log_time:
                errors.append(f"{topic}: log_time {message.log_time} is not header.sim_time_ns")

        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            errors.append("the file has no summary/statistics")
        else:
            by_topic = {}
            for cid, n in summary.statistics.channel_message_counts.items():
                t = summary.channels[cid].topic
                by_topic[t] = by_topic.get(t, 0) + n
            for t, n in by_topic.items():
                if n and counts.get(t, 0) != n:
                    errors.append(f"{t}: summary says {n} messages, read {counts.get(t, 0)}")
        names = {}
        for m in reader.iter_metadata():
            names[m.name] = dict(m.metadata)
        if "scenario_toml" not in names.get("updraft", {}):
            errors.append("metadata record `updraft` with scenario_toml missing")
        if "version" not in names.get("updraft", {}):
            errors.append("metadata record `updraft` with version missing")
        if "updraft.losses" not in names:
            errors.append("metadata record `updraft.losses` missing")

    for e in errors[:20]:
        print(e, file=sys.stderr)
    if len(errors) > 20:
        print(f"... and {len(errors) - 20} more", file=sys.stderr)
    print(json.dumps({"counts": counts, "validated": sum(counts.values()),
                      "errors": len(errors)}))
    return 1 if errors else 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(64)
    sys.exit(main(sys.argv[1]))
