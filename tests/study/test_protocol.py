import numpy as np

from mesh.agents import make_agent
from mesh.env.engine import Engine
from mesh.study.protocol import decode_state, encode_state


def test_encode_decode_roundtrip_during_play():
    eng = Engine("cramped_room")
    lay = eng.layout
    a0, a1 = make_agent("greedy", lay, seed=0), make_agent("greedy", lay, seed=1)
    a0.reset(lay, 0)
    a1.reset(lay, 1)
    s = eng.reset(1)
    kinds = set()
    for _ in range(300):
        d = encode_state(s)
        back = decode_state(d, lay)
        assert back.equals(s), back.diff(s)
        kinds |= {o[1] for o in d["o"]} | {p[2] for p in d["p"]}
        eng.step(s, np.array([[a0.act(s, None)[0], a1.act(s, None)[0]]]))
    assert {1, 3, 4} <= kinds  # onions, dishes and soups were all encoded at some point


def test_greedy_agent_cooks():
    for layout, need in [("cramped_room", 2), ("asymmetric_advantages", 3), ("forced_coordination", 1)]:
        eng = Engine(layout)
        lay = eng.layout
        agents = [make_agent("greedy", lay, seed=i) for i in range(2)]
        for i, a in enumerate(agents):
            a.reset(lay, i)
        s = eng.reset(1)
        soups = 0
        for _ in range(400):
            r = eng.step(s, np.array([[agents[0].act(s, None)[0], agents[1].act(s, None)[0]]]))
            soups += int((r.events.code == 16).sum())
        assert soups >= need, (layout, soups)
