#!/usr/bin/env python3
"""Reads a run's run.mcap with the `mcap` package and its protobuf decoder (an MCAP
reader independent of this project's Rust code) and prints, as JSON: each channel's
topic, schema, encoding and message count, the first and last joint positions, the
commands, and the summary.

    python3 -m pip install -r scripts/requirements.txt
    python3 scripts/read_mcap.py runs/<run>/run.mcap
"""
import json
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def read(path: str) -> dict:
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        counts = summary.statistics.channel_message_counts
        channels = {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas[ch.schema_id]
            channels[ch.topic] = {
                "schema": schema.name,
                "schema_encoding": schema.encoding,
                "message_encoding": ch.message_encoding,
                "messages": counts.get(cid, 0),
            }
        first = last = None
        commands = []
        for _, channel, message, decoded in reader.iter_decoded_messages(
                topics=["/joint_states", "/commands"]):
            if channel.topic == "/joint_states":
                positions = [j.position for j in decoded.joints]
                first = first or {"log_time_ns": message.log_time, "position": positions}
                last = {"log_time_ns": message.log_time, "position": positions}
            else:
                commands.append(decoded.message)
        result = None
        for _, _, message in reader.iter_messages(topics=["/summary"]):
            result = json.loads(message.data)
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return {"channels": channels, "first_joint_state": first, "last_joint_state": last,
            "commands": commands, "summary": result, "metadata": metadata}


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    # repr of a float is its shortest round trip: the CSV's own form.
    print(json.dumps(read(sys.argv[1]), indent=1))
