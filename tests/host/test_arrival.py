"""ArrivalOrder: receivers stamp and queue, one consumer merges by stamp up to the horizon."""

import queue
import random
import threading
import time

from pdfs_host.arrival import ArrivalOrder


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_horizon_is_now_or_the_oldest_stamp_in_hand():
    clock = FakeClock()
    order = ArrivalOrder(clock)
    assert order.horizon() == 100.0
    assert order.stamp("serial") == 100.0
    clock.t = 101.0
    assert order.stamp("serial") == 101.0          # still in hand since its first stamp
    assert order.stamp("udp") == 101.0
    clock.t = 105.0
    assert order.horizon() == 100.0
    order.done("serial")
    assert order.horizon() == 101.0
    order.done("udp")
    order.done("udp")                              # idempotent
    assert order.horizon() == 105.0


def test_two_receivers_merge_in_stamp_order():
    # each receiver stamps a "chunk", then takes a while (decoding) before queueing its items;
    # a consumer that takes only what is older than the horizon never sees them out of order
    order = ArrivalOrder()
    q: queue.Queue = queue.Queue()

    def receiver(name: str, seed: int) -> None:
        rng = random.Random(seed)
        for _ in range(300):
            t = order.stamp(name)
            time.sleep(rng.uniform(0, 0.0005))     # decode and dispatch after the stamp
            for k in range(rng.randint(1, 3)):
                q.put((t, name, k))
            order.done(name)
            time.sleep(rng.uniform(0, 0.0003))

    threads = [threading.Thread(target=receiver, args=(n, s)) for n, s in (("serial", 1), ("udp", 2))]
    for th in threads:
        th.start()
    taken: list = []
    held: list = []

    def consume(final: bool = False) -> None:
        horizon = float("inf") if final else order.horizon()
        while True:
            try:
                held.append(q.get_nowait())
            except queue.Empty:
                break
        held.sort(key=lambda it: it[0])
        n = next((i for i, it in enumerate(held) if it[0] >= horizon), len(held))
        taken.extend(held[:n])
        del held[:n]

    while any(th.is_alive() for th in threads):
        consume()
        time.sleep(0.0002)
    consume(final=True)
    stamps = [it[0] for it in taken]
    assert len(taken) > 600
    assert stamps == sorted(stamps)
    # both receivers' items are all there, each in its own queueing order
    for name in ("serial", "udp"):
        mine = [it for it in taken if it[1] == name]
        assert mine == sorted(mine, key=lambda it: (it[0], it[2]))
