"""Intra-process delivery between the nodes of one process (the ``graph``): the rclpy counterpart
of rclcpp's intra-process communication in a component container.

In a composed graph every sample crossed DDS three to five times on its way round the loop,
although publisher and subscriber sat in the same process: a serialised copy through Fast DDS,
a wake-up, a take, for each hop.  The bus hands the very bytes a node publishes to the other
hosted nodes that subscribe to the topic, in publication order, on the executor's thread:

* a subscription whose topic has a publisher hosted in this process is served by the bus; any
  other (a publisher in another process) is an ordinary DDS subscription.  Decided once, when
  every hosted node is built (``finalize``), from the publishers the nodes created;
* a publisher still publishes on DDS for what is outside the process: always for a hot topic
  with a consumer of the topic contract (interfaces.topics) not hosted here, so a pipeline split
  over two processes keeps its transient-local, reliable semantics; otherwise only while it has
  a DDS subscriber (``ros2 topic echo``, a recorder elsewhere), re-checked every publication
  for the first REFRESH, then every REFRESH publications, as the on-demand topics do;
* deliveries are queued, never made inside ``publish``: a callback runs only after the callback
  that published has returned (no re-entrancy).  Every timer, subscription and service
  callback of a hosted node is wrapped (``wrap``) so that the queue is drained right after it
  returns, on the executor's thread.  A drain stops after BATCH deliveries; the rest is drained
  by the spin loop (``runtime.spin``, after ``driven_by_loop``), one batch after each executor
  event, so services, parameters, timers and DDS traffic are served in between, even while a
  lockstep loop keeps the queue busy for a whole run.  An executor spun elsewhere (tests) gets a
  one-shot timer on the steady clock instead (the kick).  The kick alone starved services: with
  it, ``ros2 param get`` took 1.4 s to forever during a composed lockstep run (rclpy's
  EventsExecutor served the re-armed timer before the waiting requests); drained by the loop,
  7-93 ms.  ``defer(fn)`` runs low-priority work (a realtime
  node's periodic diagnostics) after the messages in flight;
* a *tap* (the recorder) is called inline with each publication: it only stores the bytes.

Bytes in, bytes out: the subscriber's callback is the same one its DDS subscription would call,
so validation, the Guard and the lockstep joining are unchanged and the numbers are identical.
No rclpy import at module level (the bus logic is tested without a graph).
"""
from __future__ import annotations

from collections import deque

#: deliveries per drain before the executor gets its turn (a lockstep sample is ~5 deliveries)
BATCH = 256
#: a publisher re-checks its DDS subscriber count every publication for the first REFRESH, then every REFRESH
REFRESH = 100


class Sender:
    """A hosted node's publisher: the bus's local subscribers and taps, and DDS for the rest.
    ``publish(bytes)``; ``get_subscription_count()`` = local subscribers + taps + DDS."""

    def __init__(self, bus: "LocalBus", pub, name: str, type_name: str, namespace: str, node_name: str):
        self.bus, self.pub = bus, pub
        self.name = name                  # as the node gave it (relative: eha/...)
        self.topic_name = pub.topic_name  # fully qualified, after remapping
        self.type_name, self.namespace, self.node_name = type_name, namespace, node_name
        self.qos = pub.qos_profile
        self.local = bus.subs.setdefault(self.topic_name, [])  # shared list: late routes are seen
        self.taps = bus.taps.setdefault(self.topic_name, [])
        self.always_dds = True   # until finalize knows where the consumers are
        self.dds_on = True
        self.n = 0

    def publish(self, data) -> None:
        if self.local:
            self.bus.enqueue(self.local, data)
        for tap in self.taps:
            tap(data)
        if self.always_dds:
            self.pub.publish(data)
            return
        n = self.n = self.n + 1
        if n <= REFRESH or n % REFRESH == 0:
            self.dds_on = self.pub.get_subscription_count() > 0
        if self.dds_on:
            self.pub.publish(data)

    def get_subscription_count(self) -> int:
        return len(self.local) + len(self.taps) + self.pub.get_subscription_count()


class LocalSubscription:
    """A hosted node's subscription: served by the bus when the topic has a hosted publisher,
    else the DDS subscription ``make_dds()`` creates (at ``LocalBus.finalize``)."""

    def __init__(self, bus: "LocalBus", topic_name: str, callback, make_dds):
        self.bus, self.topic_name, self.callback, self.make_dds = bus, topic_name, callback, make_dds
        self.dds = None
        self.local = False

    def get_publisher_count(self) -> int:
        if self.local:
            return len(self.bus.senders.get(self.topic_name, ()))
        return self.dds.get_publisher_count() if self.dds is not None else 0


class LocalBus:
    """Topic name -> local subscribers, the delivery queue and its drain (see the module doc)."""

    def __init__(self, batch: int = BATCH):
        self.batch = int(batch)
        self.queue: deque = deque()
        self.subs: dict = {}        # fully qualified topic -> [callback(bytes)] served locally
        self.taps: dict = {}        # fully qualified topic -> [callback(bytes)] called inline
        self.senders: dict = {}     # fully qualified topic -> [Sender]
        self.pending: list = []     # LocalSubscription not yet routed
        self.listeners: list = []   # callback(Sender) for every hosted publisher (the recorder's taps)
        self.hosted: set = set()    # (namespace, node name) of every hosted node
        self.kick = None            # the one-shot timer that drains (set by finalize)
        self.kicked = self.draining = self.final = self.in_callback = False
        self.delivered = 0
        self.deferred: deque = deque()  # low-priority work (realtime diagnostics): after the queue

    # ------------------------------------------------------------------ wiring
    def add_sender(self, sender: Sender) -> Sender:
        self.senders.setdefault(sender.topic_name, []).append(sender)
        self.hosted.add((sender.namespace, sender.node_name))
        for cb in self.listeners:
            cb(sender)
        return sender

    def subscription(self, topic_name: str, callback, make_dds) -> LocalSubscription:
        s = LocalSubscription(self, topic_name, callback, make_dds)
        if self.final:
            self._route(s)
        else:
            self.pending.append(s)
        return s

    def listen(self, callback) -> None:
        """``callback(sender)`` for every hosted publisher, those there now and those to come."""
        self.listeners.append(callback)
        for senders in list(self.senders.values()):
            for s in senders:
                callback(s)

    def tap(self, topic_name: str, callback) -> None:
        self.taps.setdefault(topic_name, []).append(callback)

    def untap(self, callback) -> None:
        for taps in self.taps.values():
            if callback in taps:
                taps.remove(callback)

    def host(self, namespace: str, node_name: str) -> None:
        self.hosted.add((namespace, node_name))

    def finalize(self, kick_timer, consumers_of=None) -> None:
        """Every hosted node is built: route the subscriptions, decide where publishers need DDS.

        ``kick_timer``: a cancelled one-shot timer (steady clock) whose callback is ``on_kick``.
        ``consumers_of(name)``: the node names that consume topic ``name`` (relative, as the
        publisher gave it), or None when the contract does not say: then DDS always."""
        self.kick = kick_timer
        for s in self.pending:
            self._route(s)
        self.pending = []
        self.final = True
        for senders in self.senders.values():
            for snd in senders:
                cons = consumers_of(snd.name) if consumers_of is not None else None
                snd.always_dds = cons is None or any((snd.namespace, c) not in self.hosted for c in cons)
        if self.queue:
            self._kick()

    def _route(self, s: LocalSubscription) -> None:
        if self.senders.get(s.topic_name):
            s.local = True
            self.subs.setdefault(s.topic_name, []).append(s.callback)
        else:
            s.dds = s.make_dds()

    # ------------------------------------------------------------------ delivery
    def enqueue(self, callbacks, data) -> None:
        q = self.queue
        for cb in callbacks:
            q.append((cb, data))
        if not (self.draining or self.kicked or self.in_callback) and self.kick is not None:
            self._kick()

    def defer(self, fn) -> None:
        """Run ``fn()`` once the queue is empty (or at the end of the drain): work that must not
        delay the messages in flight, e.g. a realtime node's periodic diagnostics."""
        self.deferred.append(fn)
        if not (self.draining or self.kicked or self.in_callback) and self.kick is not None:
            self._kick()

    def wrap(self, callback):
        """``callback`` (a hosted node's timer, subscription or service callback) followed by a
        drain: what it published is delivered as soon as it returns, on the same thread, with
        no timer in between (the kick is only the fallback)."""
        def then_drain(*args):
            outer = self.in_callback
            self.in_callback = True
            try:
                return callback(*args)
            finally:
                self.in_callback = outer
                if not outer and (self.queue or self.deferred) and not self.draining:
                    self.drain_batch()
        then_drain.__wrapped__ = callback
        return then_drain

    def driven_by_loop(self) -> None:
        """The spin loop drains from now on (``has_work`` / ``drain_batch`` between executor
        events): the kick timer is cancelled and never re-armed."""
        if self.kick is not None:
            self.kick.cancel()
        self.kick, self.kicked = None, False

    def has_work(self) -> bool:
        """Deliveries or deferred work waiting?"""
        return bool(self.queue or self.deferred)

    def drain_batch(self) -> None:
        """One batch (after a wrapped callback, from the kick, or the spin loop's call between
        executor events); kicks again if more is waiting and the kick is in use."""
        self.drain(self.batch)
        if (self.queue or self.deferred) and not self.kicked and self.kick is not None:
            self._kick()

    def _kick(self) -> None:
        self.kicked = True
        self.kick.reset()

    def on_kick(self) -> None:
        """The kick timer's callback: cancel it, drain a batch, kick again if more is queued."""
        self.kick.cancel()
        self.kicked = False
        self.drain_batch()

    def drain(self, limit: int) -> int:
        """Deliver up to ``limit`` queued messages (each to one callback); returns how many."""
        if self.draining:
            return 0
        q, n = self.queue, 0
        self.draining = True
        try:
            while q and n < limit:
                cb, data = q.popleft()
                n += 1
                cb(data)
            while self.deferred:
                self.deferred.popleft()()
        finally:
            self.draining = False
            self.delivered += n
        return n
