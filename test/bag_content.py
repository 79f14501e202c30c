"""What two lockstep runs with the same seed must share: the deterministic content of a bag
(used by the determinism tests of the separate-process and composed systems).
"""
from modal_jump.nodes.recording import read_messages

#: topics whose content depends on wall-clock timers, left out of :func:`deterministic_content`
WALL_CLOCK_TOPICS = ('/diagnostics',)


#: best-effort monitoring streams outside the lockstep loop: under load their subscriber may
#: lose samples, so two runs are compared on the stamps both recorded (values must agree).
SAMPLED_TOPICS = ('/mode_state',)


def deterministic_content(bag: str, until_ns: int) -> dict:
    """Per topic, the recorded messages with stamp <= ``until_ns`` as a sorted list of
    distinct ``(stamp_ns, payload)`` — the content two lockstep runs with the same seed must
    share.

    * payload = the decoded message (``repr``, floats exact);  duplicates removed as the bridge's
      wall-clock watchdog may re-publish a state (and the stance node re-answers it) with
      identical content.
    * ``/efficiency``: only the per-cycle fields ``(cycle_index, cycle_start, cycle_duration,
      eta_cycle, W_j+, W_m+)``, one entry per cycle — the window updates are published by a
      10 Hz wall timer.
    * :data:`WALL_CLOCK_TOPICS` left out (rates, wall-clock RTF), and unstamped messages
      (``/stance_control_node/commands`` carries the values of the stamped ``/motor_commands``).
    """
    out: dict = {}
    for m in read_messages(bag):
        if m.topic in WALL_CLOCK_TOPICS:
            continue
        msg = m.message
        if not hasattr(msg, 'header') and m.topic != '/clock':
            continue        # /stance_control_node/commands: no stamp; = /motor_commands values
        stamp = msg.clock if m.topic == '/clock' else msg.header.stamp
        t_ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        if t_ns > until_ns and m.topic != '/efficiency':
            continue
        if m.topic == '/efficiency':        # cut by the cycle's end, not the header stamp
            if msg.cycle_duration <= 0:
                continue
            if msg.cycle_start + msg.cycle_duration > until_ns * 1e-9:
                continue
            payload = (int(msg.cycle_index), msg.cycle_start, msg.cycle_duration,
                       repr(msg.eta_cycle), msg.positive_joint_work_cycle,
                       msg.positive_motor_work_cycle)
            out.setdefault(m.topic, set()).add((int(msg.cycle_index), payload))
            continue
        # The decoded content, not the CDR bytes: rmw leaves alignment padding uninitialised
        # (two equal PhaseEvents differed in the 6 padding bytes before a float64).
        out.setdefault(m.topic, set()).add((t_ns, repr(msg)))
    return {k: sorted(v) for k, v in out.items()}
