#!/usr/bin/env python3
"""Bitcraze's cflib (0.1.34, scripts/requirements-readers.txt) encodes the packets the
swarm's ground side sends a Crazyflie, for tests/tests/crtp_bytes.rs: reads a JSON list
of cases from stdin, has cflib's own public API send each one, and prints a JSON list
with, for each case in the same order, the packets cflib sent for it as hex (header byte
then data; more than one packet space-separated) or {"error": "..."} where cflib refused.

No radio and no network: a fake link driver (`fake://`) registered in cflib.crtp.CLASSES
hands every packet to an in-process vehicle that answers the way the firmware does, so a
real `Crazyflie.open_link` runs its whole connection sequence (protocol version 12, the
log and param TOCs, every param value) up to `fully_connected`. The TOCs are made from
the cases (every id a case names, with the type it gives; other ids are uint8 fillers).
The packets cflib only sends while it connects (the protocol-version request, the TOC
info and item requests) are taken from that sequence, by cflib's own port and channel of
each packet (the k-th item request of a TOC is cflib's for id k: its TocFetcher asks for
0, 1, 2, ... in turn); everything else, the log reset too, is one call of cflib's API on
the connected Crazyflie. A case's packets are those sent by the calling thread (and,
for params, by cflib's ParamUpdaterThread, which sends its queued requests), so cflib's
latency pings and its own reactions to the vehicle's answers do not count.

Case kinds (values as JSON numbers; floats exactly the f64 the test means):
  full_state {p, v, a, q, rates}, position {p, yaw}, stop, notify_setpoint_stop {ms},
  takeoff/land {height, duration, group, yaw (null: keep the current yaw)},
  go_to {p, yaw, duration, relative, linear, group}, hl_stop {group},
  set_group_mask {mask}, arm {arm}, emergency_stop, emergency_stop_watchdog,
  param_write {id, type, name?, value}, param_read {id, type, name?},
  log_create {block, vars: [[type code, id], ...]}, log_start {block, period_ms},
  log_stop {block}, log_delete {block}, log_reset,
  toc_info {sub: log|param}, toc_item {sub, id}, protocol_request, ping {t}
"""
import json
import logging
import queue
import struct
import sys
import threading
import time
import warnings
import zlib

import cflib.crtp
from cflib.crazyflie import Crazyflie
from cflib.crazyflie.log import LogConfig, LogTocElement
from cflib.crtp.crtpdriver import CRTPDriver
from cflib.crtp.crtpstack import CRTPPacket, CRTPPort
from cflib.crtp.exceptions import WrongUriType

warnings.simplefilter('ignore')
logging.disable(logging.CRITICAL)

PROTOCOL_VERSION = 12  # CRTP_PROTOCOL_VERSION of the current firmware (crtp.h)
WAIT = 5.0  # s, the longest any one answer may take in-process

SENT = []  # (thread name, cflib's port, cflib's channel, bytes) of every packet cflib sent
sent_lock = threading.Lock()


def die(msg):
    print('cflib_encode.py: ' + msg, file=sys.stderr)
    sys.exit(1)


def wait_for(cond, what):
    end = time.monotonic() + WAIT
    while not cond():
        if time.monotonic() > end:
            die('timed out waiting for ' + what)
        time.sleep(0.0005)


class Tocs:
    """The vehicle's log and param TOCs, from the ids and types the cases name."""

    def __init__(self, cases):
        self.log = {}    # id -> (group, name, type code)
        self.param = {}  # id -> (group, name, type byte)
        for c in cases:
            k = c['kind']
            if k in ('param_write', 'param_read'):
                name = c.get('name') or 'p.i%d' % c['id']
                self._put(self.param, c['id'], tuple(name.split('.')) + (c['type'],), k)
            elif k == 'log_create':
                for code, ident in c['vars']:
                    self._put(self.log, ident, ('g', 'v%d' % ident, code), k)
            elif k == 'toc_item':
                table = self.log if c['sub'] == 'log' else self.param
                table.setdefault(c['id'], None)
        # at least one entry each, and no holes: fillers are uint8
        self.log_toc = [self.log.get(i) or ('g', 'v%d' % i, 0x01)
                        for i in range(max(self.log, default=0) + 1)]
        self.param_toc = [self.param.get(i) or ('p', 'i%d' % i, 0x08)
                          for i in range(max(self.param, default=0) + 1)]

    @staticmethod
    def _put(table, ident, entry, kind):
        old = table.get(ident)
        if old is not None and old != entry:
            die('%s: id %d is %s in one case and %s in another' % (kind, ident, old, entry))
        table[ident] = entry


PTYPE = {0x08: '<B', 0x09: '<H', 0x0A: '<I', 0x00: '<b', 0x01: '<h', 0x02: '<i', 0x06: '<f'}


class FakeVehicle:
    """Answers as the firmware does (the formats of /work/notes/crtp-protocol.md)."""

    def __init__(self, tocs):
        self.tocs = tocs

    def handle(self, header, d):
        port, ch = (header >> 4) & 0x0F, header & 0x03
        d = bytes(d)
        out = []

        def reply(p, c, payload):
            out.append(CRTPPacket((p << 4) | c, bytes(payload)))
        log_toc, param_toc = self.tocs.log_toc, self.tocs.param_toc
        if port == 15 and ch == 1:
            reply(15, 1, b'Bitcraze Crazyflie'.ljust(30, b'\0'))
        elif port == 15 and ch == 0:
            reply(15, 0, d)
        elif port == 13 and ch == 1 and d[:1] == b'\0':
            reply(13, 1, b'\0' + struct.pack('<i', PROTOCOL_VERSION))
        elif port == 5 and ch == 1:
            reply(5, 1, bytes([d[0], d[1] if len(d) > 1 else 0, 0]))
        elif port == 5 and ch == 0:
            if d[0] == 3:
                reply(5, 0, struct.pack('<BHIBB', 3, len(log_toc), zlib.crc32(repr(log_toc).encode()), 16, 128))
            elif d[0] == 2:
                i = struct.unpack('<H', d[1:3])[0]
                g, n, t = log_toc[i]
                reply(5, 0, struct.pack('<BHB', 2, i, t) + g.encode() + b'\0' + n.encode() + b'\0')
        elif port == 4 and ch == 0 and d[:1] == b'\1':
            reply(4, 0, bytes([1, 0]))
        elif port == 2 and ch == 0:
            if d[0] == 3:
                reply(2, 0, struct.pack('<BHI', 3, len(param_toc), zlib.crc32(repr(param_toc).encode())))
            elif d[0] == 2:
                i = struct.unpack('<H', d[1:3])[0]
                g, n, t = param_toc[i]
                reply(2, 0, struct.pack('<BHB', 2, i, t) + g.encode() + b'\0' + n.encode() + b'\0')
        elif port == 2 and ch == 1:
            i = struct.unpack('<H', d[0:2])[0]
            reply(2, 1, d[0:2] + b'\0' + struct.pack(PTYPE[param_toc[i][2] & 0x0F], 0))
        elif port == 2 and ch == 2:
            reply(2, 2, d)
        elif port == 8:
            reply(8, 0, (d + b'\0\0\0')[:3] + b'\0')
        elif port == 9 and ch == 1 and d[:1] == b'\1':
            reply(9, 1, bytes([0x81, 1, d[1]]))
        return out


class FakeDriver(CRTPDriver):
    vehicle = None

    def __init__(self):
        CRTPDriver.__init__(self)
        self.needs_resending = False  # as cflib 0.1.34's UDP driver
        self.q = queue.Queue()

    def connect(self, uri, radio_link_statistics_callback, link_error_callback):
        if not uri.startswith('fake://'):
            raise WrongUriType('not fake')

    def send_packet(self, pk):
        with sent_lock:
            SENT.append((threading.current_thread().name, pk.port, pk.channel,
                         bytes([pk.header]) + bytes(pk.data)))
        for a in FakeDriver.vehicle.handle(pk.header, pk.data):
            self.q.put(a)

    def receive_packet(self, wait=0):
        try:
            return self.q.get(True, wait if wait > 0 else 0.01)
        except queue.Empty:
            return None

    def close(self):
        pass

    def get_status(self):
        return ''

    def get_name(self):
        return 'fake'

    def scan_interface(self, address=None):
        return []


def hexes(packets):
    return ' '.join(p.hex() for p in packets)


def connect(tocs):
    FakeDriver.vehicle = FakeVehicle(tocs)
    cflib.crtp.CLASSES.insert(0, FakeDriver)
    cf = Crazyflie()
    done = threading.Event()
    cf.fully_connected.add_callback(lambda uri: done.set())
    cf.open_link('fake://0')
    if not done.wait(30):
        die('cflib did not connect to the fake vehicle')
    if cf.platform.get_protocol_version() != PROTOCOL_VERSION:
        die('cflib sees protocol %s' % cf.platform.get_protocol_version())
    return cf


def connection_packets():
    """What cflib sent while it connected: the first protocol request, and each TOC's
    info request and item requests (the k-th for id k: cflib's TocFetcher asks for 0, 1,
    2, ... in turn, each after the answer to the one before)."""
    with sent_lock:
        seq = list(SENT)
    on = [(port, ch, b) for _, port, ch, b in seq]

    def first(port, ch):
        for p, c, b in on:
            if p == port and c == ch:
                return b
        die('cflib sent no packet on port %d channel %d while connecting' % (port, ch))
    toc = {}
    for sub, port in (('log', CRTPPort.LOGGING), ('param', CRTPPort.PARAM)):
        ps = [b for p, c, b in on if p == port and c == 0]  # the TOC channel: info, then items
        toc[sub] = (ps[0], ps[1:])
    return {
        'protocol_request': first(CRTPPort.PLATFORM, 1),
        'toc': toc,
    }


def main():
    cases = json.load(sys.stdin)
    tocs = Tocs(cases)
    cf = connect(tocs)
    conn = connection_packets()
    if len(conn['toc']['log'][1]) != len(tocs.log_toc) or len(conn['toc']['param'][1]) != len(tocs.param_toc):
        die('cflib asked for %d log and %d param TOC items, the TOCs have %d and %d'
            % (len(conn['toc']['log'][1]), len(conn['toc']['param'][1]), len(tocs.log_toc), len(tocs.param_toc)))
    c, hl, sup = cf.commander, cf.high_level_commander, cf.supervisor
    main_name = threading.current_thread().name
    pname = {i: '%s.%s' % (g, n) for i, (g, n, _) in enumerate(tocs.param_toc)}
    lname = {i: '%s.%s' % (g, n) for i, (g, n, _) in enumerate(tocs.log_toc)}

    def new_config(block, period_ms=100, variables=((0x01, 0),)):
        lc = LogConfig(name='b%d' % block, period_in_ms=period_ms)
        for code, ident in variables:
            lc.add_variable(lname[ident], LogTocElement.get_cstring_from_id(code))
        cf.log._config_id_counter = block  # cflib numbers blocks itself: give it this one
        cf.log.add_config(lc)
        return lc

    out = []
    for case in cases:
        k = case['kind']
        with sent_lock:
            mark = len(SENT)
        asynchronous = False  # sent by cflib's ParamUpdaterThread from its queue
        tidy = None
        try:
            if k == 'full_state':
                r = case['rates']
                c.send_full_state_setpoint(case['p'], case['v'], case['a'], case['q'], r[0], r[1], r[2])
            elif k == 'position':
                x, y, z = case['p']
                c.send_position_setpoint(x, y, z, case['yaw'])
            elif k == 'stop':
                c.send_stop_setpoint()
            elif k == 'notify_setpoint_stop':
                c.send_notify_setpoint_stop(remain_valid_milliseconds=case['ms'])
            elif k in ('takeoff', 'land'):
                f = hl.takeoff if k == 'takeoff' else hl.land
                f(case['height'], case['duration'], group_mask=case['group'], yaw=case['yaw'])
            elif k == 'go_to':
                x, y, z = case['p']
                hl.go_to(x, y, z, case['yaw'], case['duration'], relative=case['relative'],
                         linear=case['linear'], group_mask=case['group'])
            elif k == 'hl_stop':
                hl.stop(group_mask=case['group'])
            elif k == 'set_group_mask':
                hl.set_group_mask(group_mask=case['mask'])
            elif k == 'arm':
                sup.send_arming_request(case['arm'])
            elif k == 'emergency_stop':
                sup.send_emergency_stop()
            elif k == 'emergency_stop_watchdog':
                sup.send_emergency_stop_watchdog()
            elif k == 'param_write':
                v = case['value']
                asynchronous = True
                cf.param.set_value(pname[case['id']], repr(float(v)) if (case['type'] & 0x0F) in (5, 6, 7) else str(int(v)))
            elif k == 'param_read':
                asynchronous = True
                cf.param.request_param_update(pname[case['id']])
            elif k == 'log_create':
                lc = new_config(case['block'], variables=case['vars'])
                lc.create()
                tidy = lc
            elif k == 'log_start':
                lc = new_config(case['block'], period_ms=case['period_ms'])
                with sent_lock:
                    before = len(SENT)
                lc.create()  # START only goes to a block the vehicle has: create it first
                wait_for(lambda: lc.added, 'the log block to be added')
                with sent_lock:
                    del SENT[before:]
                lc.start()
                tidy = lc
            elif k in ('log_stop', 'log_delete'):
                lc = new_config(case['block'])
                (lc.stop if k == 'log_stop' else lc.delete)()
                tidy = lc
            elif k == 'log_reset':
                cf.log.reset()
            elif k == 'toc_info':
                with sent_lock:
                    SENT.append((main_name, None, None, conn['toc'][case['sub']][0]))
            elif k == 'toc_item':
                with sent_lock:
                    SENT.append((main_name, None, None, conn['toc'][case['sub']][1][case['id']]))
            elif k == 'protocol_request':
                with sent_lock:
                    SENT.append((main_name, None, None, conn['protocol_request']))
            elif k == 'ping':
                # cflib's latency ping (`<Bd`: 0 and time.time()), at the case's time
                stats = sys.modules['cflib.crazyflie.link_statistics']
                real = stats.time.time
                stats.time.time = lambda: case['t']
                try:
                    cf.link_statistics.latency.ping()
                finally:
                    stats.time.time = real
            else:
                die('unknown case kind %r' % k)
        except Exception as e:  # cflib refused the values (struct.error and the like)
            t = type(e)
            name = t.__name__ if t.__module__ == 'builtins' else '%s.%s' % (t.__module__, t.__name__)
            out.append({'error': '%s: %s' % (name, e)})
            continue

        def mine():
            with sent_lock:
                return [b for t, _, _, b in SENT[mark:]
                        if t == main_name or (asynchronous and t == 'ParamUpdaterThread')]
        if asynchronous:
            wait_for(lambda: len(mine()) >= 1, 'cflib to send the %s' % k)
        got = mine()
        if tidy is not None:
            # the vehicle has it now (and cflib answers its create with a start):
            # forget every block, so the next case may use the same number again
            wait_for(lambda: tidy.added or k not in ('log_create', 'log_start'), 'the log block')
            cf.log.reset()
            with sent_lock:
                del SENT[mark:]
        out.append(hexes(got))
    cf.close_link()
    json.dump(out, sys.stdout)
    print()


if __name__ == '__main__':
    main()
