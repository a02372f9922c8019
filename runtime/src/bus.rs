//! The iceoryx2 side of a component process: its node and typed ports on one bus.
//!
//! Every service is named `updraft/<bus>/<topic>` ([`updraft_interfaces::service_name`])
//! and opened with the same quality of service by every process ([`qos`]), so any
//! process may come up first. Ports wrap iceoryx2's:
//! - [`Out`] / [`In`]: a fixed-size payload topic; `In` queues what it receives, in
//!   order, for the shell to hand to the core tick by tick;
//! - [`CloudOut`] / [`CloudIn`]: the particle cloud, a slice topic with a user header;
//! - [`AckOut`] / [`AckIn`]: a component's tick acknowledgements (the lockstep clock);
//! - [`Wake`] / [`Waker`]: the per-process event service: publishers notify it after
//!   a batch so the process blocks until there is something to do.

use std::collections::VecDeque;
use std::fmt::Debug;
use std::time::{SystemTime, UNIX_EPOCH};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use std::cell::{Cell, RefCell};
use updraft_interfaces::{
    Particle, ParticleCloudHeader, TickAck, Topic, TopicCounts, ZeroCopySend, service_name,
    tick_ack_topic, validate_bus, wake_topic,
};

use crate::RuntimeError;
use crate::component::ComponentId;

/// Quality of service of every service of the bench. Every process uses these same
/// figures (iceoryx2 refuses to open a service with stricter requirements than it was
/// created with).
pub mod qos {
    /// Subscriber buffer (per publisher) of the per-tick topics. In lockstep nothing
    /// is ever more than `d + RECORDER_WINDOW_TICKS` (≤ 178) ticks from being consumed,
    /// so this never fills; see [`crate::lockstep`].
    pub const TICK_TOPIC_BUFFER: usize = 512;
    /// Subscriber buffer of the particle cloud (one message every ≥ 8 ticks).
    pub const CLOUD_BUFFER: usize = 32;
    /// Clouds are at most one per this many plant ticks, so [`CLOUD_BUFFER`] holds
    /// the recorder's whole window.
    pub const CLOUD_MIN_INTERVAL_TICKS: u64 = 8;
    /// Largest decimated particle cloud, particles.
    pub const CLOUD_MAX_PARTICLES: usize = 1024;
    /// Publishers per topic (Health has one per component).
    pub const MAX_PUBLISHERS: usize = 8;
    /// Subscribers per topic: the bench's own plus room for observers (`updraft run`,
    /// user tools).
    pub const MAX_SUBSCRIBERS: usize = 12;
    pub const MAX_NODES: usize = 32;
    pub const MAX_NOTIFIERS: usize = 16;
    pub const MAX_LISTENERS: usize = 4;
}

/// Node and wake-service name of the launcher (`updraft run`) on a bus.
pub const LAUNCHER: &str = "run";

/// Event ids on a process's wake service.
pub mod wake_id {
    /// New data or acknowledgements to look at.
    pub const DATA: usize = 1;
    /// A component finished creating its ports (sent to the plant and `updraft run`).
    pub const READY: usize = 2;
    /// Stop now: finish what is open (the recorder closes its file) and exit.
    pub const SHUTDOWN: usize = 3;
}

/// Wall-clock time, ns since the Unix epoch (for latency figures and MCAP
/// `publish_time`; never for decisions in lockstep).
pub fn wall_time_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

fn ipc_err(what: impl std::fmt::Display, e: impl Debug) -> RuntimeError {
    RuntimeError::Ipc(format!("{what}: {e:?}"))
}

/// One process's attachment to a bus: its iceoryx2 node.
pub struct Bus {
    node: Node<ipc::Service>,
    bus: String,
    me: String,
}

impl Bus {
    /// Creates the node `updraft/<bus>/<me>` and removes what dead nodes (a crashed
    /// earlier run) left behind, so they never block this run. Returns the bus and the
    /// number of dead nodes cleaned up.
    pub fn open(bus: &str, me: &str) -> Result<(Self, u64), RuntimeError> {
        Self::open_with(bus, me, true)
    }

    /// As [`Self::open`] without the dead-node cleanup: for a second node in the same
    /// process (tests). iceoryx2 judges a node alive by a lock its process holds, so a
    /// process sees its own other nodes as dead and would remove their ports.
    pub fn open_sibling(bus: &str, me: &str) -> Result<Self, RuntimeError> {
        Self::open_with(bus, me, false).map(|(b, _)| b)
    }

    fn open_with(bus: &str, me: &str, cleanup: bool) -> Result<(Self, u64), RuntimeError> {
        validate_bus(bus).map_err(RuntimeError::Config)?;
        // iceoryx2 warns that no config file was loaded (the defaults are what we
        // want); keep its log to errors unless IOX2_LOG_LEVEL says otherwise.
        set_log_level_from_env_or(LogLevel::Error);
        let name = NodeName::new(&format!("updraft/{bus}/{me}"))
            .map_err(|e| ipc_err("invalid node name", e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .create::<ipc::Service>()
            .map_err(|e| ipc_err("cannot create the iceoryx2 node", e))?;
        let cleaned = if cleanup {
            node.try_cleanup_dead_nodes().cleanups
        } else {
            0
        };
        Ok((
            Self {
                node,
                bus: bus.to_string(),
                me: me.to_string(),
            },
            cleaned,
        ))
    }

    /// The bus name.
    pub fn bus(&self) -> &str {
        &self.bus
    }

    /// This process's name on the bus.
    pub fn me(&self) -> &str {
        &self.me
    }

    fn name(&self, topic: &str) -> Result<ServiceName, RuntimeError> {
        ServiceName::new(&service_name(&self.bus, topic))
            .map_err(|e| ipc_err(format!("invalid service name for {topic}"), e))
    }

    fn pubsub<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: &str,
        buffer: usize,
    ) -> Result<PubSubFactory<ipc::Service, T, ()>, RuntimeError> {
        self.node
            .service_builder(&self.name(topic)?)
            .publish_subscribe::<T>()
            // Never block a publisher on a slow observer: the bench's own subscribers
            // never fill (lockstep flow control), and any overwrite shows up as a
            // sequence gap, which the recorder counts and the run reports.
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(buffer)
            .history_size(0)
            .max_publishers(qos::MAX_PUBLISHERS)
            .max_subscribers(qos::MAX_SUBSCRIBERS)
            .max_nodes(qos::MAX_NODES)
            .open_or_create()
            .map_err(|e| ipc_err(format!("cannot open service {topic}"), e))
    }

    /// A publisher of a fixed-size topic.
    pub fn publisher<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: Topic,
    ) -> Result<Out<T>, RuntimeError> {
        let f = self.pubsub::<T>(topic.name(), qos::TICK_TOPIC_BUFFER)?;
        let publisher = f
            .publisher_builder()
            .create()
            .map_err(|e| ipc_err(format!("cannot create a publisher on {topic}"), e))?;
        Ok(Out { publisher, topic })
    }

    /// A subscriber of a fixed-size topic.
    pub fn subscriber<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: Topic,
    ) -> Result<In<T>, RuntimeError> {
        let f = self.pubsub::<T>(topic.name(), qos::TICK_TOPIC_BUFFER)?;
        let subscriber = f
            .subscriber_builder()
            .buffer_size(qos::TICK_TOPIC_BUFFER)
            .create()
            .map_err(|e| ipc_err(format!("cannot create a subscriber on {topic}"), e))?;
        Ok(In {
            subscriber,
            queue: VecDeque::new(),
            topic,
        })
    }

    fn cloud_service(
        &self,
    ) -> Result<PubSubFactory<ipc::Service, [Particle], ParticleCloudHeader>, RuntimeError> {
        let topic = Topic::ParticleCloud.name();
        self.node
            .service_builder(&self.name(topic)?)
            .publish_subscribe::<[Particle]>()
            .user_header::<ParticleCloudHeader>()
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(qos::CLOUD_BUFFER)
            .history_size(0)
            .max_publishers(qos::MAX_PUBLISHERS)
            .max_subscribers(qos::MAX_SUBSCRIBERS)
            .max_nodes(qos::MAX_NODES)
            .open_or_create()
            .map_err(|e| ipc_err("cannot open the particle cloud service", e))
    }

    /// The particle-cloud publisher (slices of up to [`qos::CLOUD_MAX_PARTICLES`]).
    pub fn cloud_publisher(&self) -> Result<CloudOut, RuntimeError> {
        let publisher = self
            .cloud_service()?
            .publisher_builder()
            .initial_max_slice_len(qos::CLOUD_MAX_PARTICLES)
            .create()
            .map_err(|e| ipc_err("cannot create the particle cloud publisher", e))?;
        Ok(CloudOut { publisher })
    }

    /// The particle-cloud subscriber.
    pub fn cloud_subscriber(&self) -> Result<CloudIn, RuntimeError> {
        let subscriber = self
            .cloud_service()?
            .subscriber_builder()
            .buffer_size(qos::CLOUD_BUFFER)
            .create()
            .map_err(|e| ipc_err("cannot create the particle cloud subscriber", e))?;
        Ok(CloudIn {
            subscriber,
            queue: VecDeque::new(),
        })
    }

    /// This process's acknowledgement publisher. Create it last: its existence is the
    /// sign that every other port of the process exists ([`AckIn::is_connected`]).
    pub fn ack_publisher(&self, me: ComponentId) -> Result<AckOut, RuntimeError> {
        let topic = tick_ack_topic(me.name());
        let f = self.pubsub::<TickAck>(&topic, qos::TICK_TOPIC_BUFFER)?;
        let publisher = f
            .publisher_builder()
            .create()
            .map_err(|e| ipc_err(format!("cannot create a publisher on {topic}"), e))?;
        Ok(AckOut {
            publisher,
            component: me.code(),
            seq: 0,
        })
    }

    /// A subscriber to `of`'s acknowledgements.
    pub fn ack_subscriber(&self, of: ComponentId) -> Result<AckIn, RuntimeError> {
        let topic = tick_ack_topic(of.name());
        let factory = self.pubsub::<TickAck>(&topic, qos::TICK_TOPIC_BUFFER)?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(qos::TICK_TOPIC_BUFFER)
            .create()
            .map_err(|e| ipc_err(format!("cannot create a subscriber on {topic}"), e))?;
        Ok(AckIn {
            of,
            subscriber,
            factory,
        })
    }

    fn wake_service(&self, of: &str) -> Result<EventFactory<ipc::Service>, RuntimeError> {
        self.node
            .service_builder(&self.name(&wake_topic(of))?)
            .event()
            .max_notifiers(qos::MAX_NOTIFIERS)
            .max_listeners(qos::MAX_LISTENERS)
            .max_nodes(qos::MAX_NODES)
            .open_or_create()
            .map_err(|e| ipc_err(format!("cannot open the wake service of {of}"), e))
    }

    /// This process's own wake-up listener (`of` is its name on the bus).
    pub fn wake_listener(&self, of: &str) -> Result<Wake, RuntimeError> {
        let listener = self
            .wake_service(of)?
            .listener_builder()
            .create()
            .map_err(|e| ipc_err(format!("cannot create the wake listener of {of}"), e))?;
        Ok(Wake { listener })
    }

    /// A notifier that wakes process `of`.
    pub fn waker(&self, of: &str) -> Result<Waker, RuntimeError> {
        let service = self.wake_service(of)?;
        let notifier = service
            .notifier_builder()
            .create()
            .map_err(|e| ipc_err(format!("cannot create a notifier for {of}"), e))?;
        Ok(Waker {
            notifier: RefCell::new(notifier),
            service,
            of: of.to_string(),
            misses: Cell::new(0),
        })
    }
}

/// Publisher of a fixed-size topic.
pub struct Out<T: Debug + ZeroCopySend + Copy + 'static> {
    publisher: Publisher<ipc::Service, T, ()>,
    topic: Topic,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Out<T> {
    /// Publishes one message and counts it in `counts` (the tick's
    /// [`TickAck::published`]).
    pub fn send(&self, msg: &T, counts: &mut TopicCounts) -> Result<(), RuntimeError> {
        self.publisher
            .send_copy(*msg)
            .map_err(|e| ipc_err(format!("cannot publish on {}", self.topic), e))?;
        counts.add(self.topic);
        Ok(())
    }

    pub fn topic(&self) -> Topic {
        self.topic
    }
}

/// Subscriber of a fixed-size topic, with the queue of what it received.
pub struct In<T: Debug + ZeroCopySend + Copy + 'static> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    queue: VecDeque<T>,
    topic: Topic,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> In<T> {
    /// Moves everything received so far into the queue; returns how many.
    pub fn drain(&mut self) -> Result<usize, RuntimeError> {
        let mut n = 0;
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(|e| ipc_err(format!("cannot receive on {}", self.topic), e))?
        {
            self.queue.push_back(*s.payload());
            n += 1;
        }
        Ok(n)
    }

    /// The received, not yet taken messages, oldest first.
    pub fn queue(&mut self) -> &mut VecDeque<T> {
        &mut self.queue
    }

    /// Takes the `count` oldest messages (those an ack said belong to the tick); the
    /// last of them is returned (per-tick topics carry at most one per tick). Returns
    /// `Err(missing)` if fewer were queued.
    pub fn take(&mut self, count: u32) -> Result<Option<T>, u32> {
        let mut last = None;
        for i in 0..count {
            match self.queue.pop_front() {
                Some(m) => last = Some(m),
                None => return Err(count - i),
            }
        }
        Ok(last)
    }

    /// Drops the queued messages of ticks before `tick` (`tick_of` reads a message's
    /// tick): what a restarted process received for ticks its predecessor was down
    /// for. Returns how many.
    pub fn drop_before(&mut self, tick: u64, tick_of: impl Fn(&T) -> u64) -> usize {
        let mut n = 0;
        while self.queue.front().is_some_and(|m| tick_of(m) < tick) {
            self.queue.pop_front();
            n += 1;
        }
        n
    }

    /// Drops everything queued, keeping the newest (for observers that want the
    /// latest value only).
    pub fn latest(&mut self) -> Option<T> {
        let last = self.queue.pop_back();
        self.queue.clear();
        last
    }

    pub fn topic(&self) -> Topic {
        self.topic
    }
}

/// Publisher of the particle cloud.
pub struct CloudOut {
    publisher: Publisher<ipc::Service, [Particle], ParticleCloudHeader>,
}

impl CloudOut {
    /// Publishes one cloud (at most [`qos::CLOUD_MAX_PARTICLES`] particles).
    pub fn send(
        &self,
        header: &ParticleCloudHeader,
        particles: &[Particle],
        counts: &mut TopicCounts,
    ) -> Result<(), RuntimeError> {
        let n = particles.len().min(qos::CLOUD_MAX_PARTICLES);
        let mut sample = self
            .publisher
            .loan_slice_uninit(n)
            .map_err(|e| ipc_err("cannot loan a particle cloud", e))?;
        let mut h = *header;
        h.count = n as u32;
        *sample.user_header_mut() = h;
        let sample = sample.write_from_slice(&particles[..n]);
        sample
            .send()
            .map_err(|e| ipc_err("cannot publish the particle cloud", e))?;
        counts.add(Topic::ParticleCloud);
        Ok(())
    }
}

/// Subscriber of the particle cloud, with its queue.
pub struct CloudIn {
    subscriber: Subscriber<ipc::Service, [Particle], ParticleCloudHeader>,
    queue: VecDeque<(ParticleCloudHeader, Vec<Particle>)>,
}

impl CloudIn {
    pub fn drain(&mut self) -> Result<usize, RuntimeError> {
        let mut n = 0;
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(|e| ipc_err("cannot receive the particle cloud", e))?
        {
            self.queue
                .push_back((*s.user_header(), s.payload().to_vec()));
            n += 1;
        }
        Ok(n)
    }

    pub fn queue(&mut self) -> &mut VecDeque<(ParticleCloudHeader, Vec<Particle>)> {
        &mut self.queue
    }
}

/// Publisher of this process's tick acknowledgements.
pub struct AckOut {
    publisher: Publisher<ipc::Service, TickAck, ()>,
    component: u32,
    seq: u64,
}

impl AckOut {
    /// Acknowledges one tick: `published` counts what was published for it.
    pub fn send(
        &mut self,
        tick: u64,
        sim_time_ns: u64,
        published: TopicCounts,
        flags: u32,
    ) -> Result<TickAck, RuntimeError> {
        self.send_with(tick, sim_time_ns, published, flags, 0, 1)
    }

    /// As [`Self::send`] with the plant's realtime figures.
    pub fn send_with(
        &mut self,
        tick: u64,
        sim_time_ns: u64,
        published: TopicCounts,
        flags: u32,
        start_lateness_ns: u64,
        on_time: u32,
    ) -> Result<TickAck, RuntimeError> {
        self.send_ack(TickAck {
            header: updraft_interfaces::Header {
                sim_time_ns,
                tick,
                seq: 0,
            },
            flags,
            published,
            start_lateness_ns,
            on_time,
            ..Default::default()
        })
    }

    /// Publishes `ack` with this stream's component, sequence number and wall time.
    pub fn send_ack(&mut self, mut ack: TickAck) -> Result<TickAck, RuntimeError> {
        ack.header.seq = self.seq;
        ack.component = self.component;
        ack.wall_time_ns = wall_time_ns();
        self.publisher
            .send_copy(ack)
            .map_err(|e| ipc_err("cannot publish a tick acknowledgement", e))?;
        self.seq += 1;
        Ok(ack)
    }
}

/// The components of `acks` whose process is up (`connected`) or not yet
/// (`!connected`), in the order of `acks`.
pub fn ack_streams(acks: &[AckIn], connected: bool) -> Vec<ComponentId> {
    acks.iter()
        .filter(|a| a.is_connected() == connected)
        .map(|a| a.of())
        .collect()
}

/// Subscriber of one component's tick acknowledgements.
pub struct AckIn {
    of: ComponentId,
    subscriber: Subscriber<ipc::Service, TickAck, ()>,
    factory: PubSubFactory<ipc::Service, TickAck, ()>,
}

impl AckIn {
    /// Whose acks these are.
    pub fn of(&self) -> ComponentId {
        self.of
    }

    /// Whether the component's process is up: it created its ack publisher, which it
    /// does after every other port.
    pub fn is_connected(&self) -> bool {
        self.factory.dynamic_config().number_of_publishers() > 0
    }

    /// Everything received so far, oldest first, to `f`.
    pub fn drain(&mut self, mut f: impl FnMut(TickAck)) -> Result<usize, RuntimeError> {
        let mut n = 0;
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(|e| ipc_err(format!("cannot receive acks of {}", self.of), e))?
        {
            f(*s.payload());
            n += 1;
        }
        Ok(n)
    }
}

/// A process's wake-up listener (attached to its [`crate::EventLoop`]).
pub struct Wake {
    pub(crate) listener: Listener<ipc::Service>,
}

/// Wakes one other process.
pub struct Waker {
    notifier: RefCell<Notifier<ipc::Service>>,
    service: EventFactory<ipc::Service>,
    of: String,
    /// Notifications in a row that reached no listener.
    misses: Cell<u64>,
}

impl Waker {
    /// Wakes the process with event `id` (see [`wake_id`]).
    ///
    /// A notification that reaches no listener is retried with a new notifier at the
    /// 1st, 2nd, 4th, 8th, … miss in a row: iceoryx2 (0.10) connects a notifier to the
    /// listeners when it is created and when the service's listener list changes,
    /// and drops a connection that failed to open (an interrupt, an internal error)
    /// without retrying it, so a notifier can stay deaf to a listener that exists.
    pub fn notify(&self, id: usize) -> Result<(), RuntimeError> {
        let event = EventId::new(id);
        let send = |n: &Notifier<ipc::Service>| {
            n.notify_with_custom_event_id(event)
                .map_err(|e| ipc_err(format!("cannot wake {}", self.of), e))
        };
        if send(&self.notifier.borrow())? > 0 {
            self.misses.set(0);
            return Ok(());
        }
        let misses = self.misses.get() + 1;
        self.misses.set(misses);
        if misses.is_power_of_two()
            && let Ok(fresh) = self.service.notifier_builder().create()
        {
            *self.notifier.borrow_mut() = fresh;
            if send(&self.notifier.borrow())? > 0 {
                self.misses.set(0);
            }
        }
        Ok(())
    }

    /// Whether the last notification reached a listener.
    pub fn reached_last(&self) -> bool {
        self.misses.get() == 0
    }

    /// Whom this wakes.
    pub fn of(&self) -> &str {
        &self.of
    }
}
