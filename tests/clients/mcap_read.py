"""Reads a margbus flight log with the stock Python readers (mcap, mcap-protobuf-support),
decoding every message through the schemas the file carries: a whole file with the indexed
reader, one cut short (no footer: a crash, a full disk) with the streaming reader, as a user
would. Prints one JSON object: the reader used,
messages per topic, the samples' first and last seq and whether they are contiguous, the
schema of each topic, and the error that ended the reading if the file was cut short."""
import json
import sys

from mcap.reader import NonSeekingReader, make_reader
from mcap_protobuf.decoder import DecoderFactory


def main(path):
    counts, schemas, seqs, error = {}, {}, [], None
    with open(path, "rb") as f:
        f.seek(-8, 2)
        whole = f.read(8) == b"\x89MCAP0\r\n"
        f.seek(0)
        if whole:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
        else:
            reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
        try:
            # in file order: sorting by log time would read to the end before yielding
            for schema, channel, message, proto in reader.iter_decoded_messages(
                log_time_order=False
            ):
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                schemas[channel.topic] = schema.name
                if channel.topic == "margbus/marg":
                    seqs.append(proto.seq)
                    assert len(proto.gyro_rad_s) == 3
                elif schema.name == "foxglove.FrameTransform":
                    assert proto.parent_frame_id == "ned", proto.parent_frame_id
        except Exception as e:  # a file cut short ends in a partial record
            error = f"{type(e).__name__}: {e}"
    contiguous = all(b == a + 1 for a, b in zip(seqs, seqs[1:]))
    print(json.dumps({
        "reader": type(reader).__name__,
        "counts": counts,
        "schemas": schemas,
        "first_seq": seqs[0] if seqs else None,
        "last_seq": seqs[-1] if seqs else None,
        "contiguous": contiguous,
        "error": error,
    }))


if __name__ == "__main__":
    main(sys.argv[1])
