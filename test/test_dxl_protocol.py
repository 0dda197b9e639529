"""Protocol 2.0 framing against the e-Manual's example packets and dynamixel_sdk's own code."""
import random

from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

from mirrax_control.dynamixel import protocol as pr

# (instruction or status packet) from the e-Manual's Protocol 2.0 page
MANUAL_PACKETS = [
    "ff ff fd 00 01 03 00 01 19 4e",                                     # ping ID 1
    "ff ff fd 00 01 07 00 55 00 06 04 26 65 5d",                         # its status
    "ff ff fd 00 01 07 00 02 84 00 04 00 1d 15",                         # read 132, 4 bytes
    "ff ff fd 00 01 08 00 55 00 a6 00 00 00 8c c0",                      # its status
    "ff ff fd 00 01 09 00 03 74 00 00 02 00 00 ca 89",                   # write 512 to 116
    "ff ff fd 00 fe 09 00 82 84 00 04 00 01 02 ce fa",                   # sync read IDs 1, 2
    "ff ff fd 00 fe 11 00 83 74 00 04 00 01 96 00 00 00 02 aa 00 00 00 82 87",  # sync write
    "ff ff fd 00 01 03 00 08 2f 4e",                                     # reboot
]


def test_crc_and_encoding_match_the_manual() -> None:
    for text in MANUAL_PACKETS:
        raw = bytes.fromhex(text)
        assert pr.crc16(raw[:-2]) == int.from_bytes(raw[-2:], "little"), text
        assert pr.encode(raw[4], raw[7], raw[8:-2]) == raw, text


def test_crc_and_stuffing_match_the_sdk() -> None:
    sdk = Protocol2PacketHandler()
    rng = random.Random(6)
    for _ in range(200):
        params = bytes(rng.choice([0xFF, 0xFD, 0x00, rng.randrange(256)]) for _ in range(rng.randrange(1, 40)))
        packet = [0xFF, 0xFF, 0xFD, 0x00, 7, 0, 0, pr.INST_WRITE, *params, 0, 0]
        length = len(params) + 3
        packet[5], packet[6] = length & 0xFF, length >> 8
        stuffed = sdk.addStuffing(packet)
        out_len = stuffed[5] | stuffed[6] << 8
        crc = sdk.updateCRC(0, stuffed, out_len + 5)
        frame = bytes(stuffed[:out_len + 5]) + bytes([crc & 0xFF, crc >> 8])
        assert pr.encode(7, pr.INST_WRITE, params) == frame
        assert pr.unstuff(pr.stuff(params)) == params


def test_parser_resynchronises_and_splits() -> None:
    frames = [bytes.fromhex(t) for t in MANUAL_PACKETS[:3]]
    stream = b"\x00\xff\x12" + frames[0] + b"\xff\xff" + frames[1] + frames[2]
    parser = pr.PacketParser()
    got = [p for i in range(0, len(stream), 5) for p in parser.feed(stream[i:i + 5])]
    assert [(p.dxl_id, p.instruction, p.crc_ok) for p in got] == [
        (1, pr.INST_PING, True), (1, pr.INST_STATUS, True), (1, pr.INST_READ, True)]
    assert got[2].params == bytes([0x84, 0, 4, 0])


def test_parser_flags_bad_crc_and_unstuffs() -> None:
    params = bytes([0x74, 0x00, 0xFF, 0xFF, 0xFD, 0x00])
    frame = pr.encode(3, pr.INST_WRITE, params)
    assert b"\xff\xff\xfd\xfd" in frame
    parser = pr.PacketParser()
    (good,) = parser.feed(frame)
    assert good.crc_ok and good.params == params
    (bad,) = parser.feed(frame[:-1] + bytes([frame[-1] ^ 1]))
    assert not bad.crc_ok and bad.dxl_id == 3
