//! Opening margbus's services with the settings every side agrees on, and the domain's
//! iceoryx2 configuration (needs `std`: iceoryx2's nodes and services live in a process).

use crate::*;
use core::fmt;
use iceoryx2::port::event_id::EventId;
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue, AttributeVerifier};
use iceoryx2::service::port_factory::{event, publish_subscribe};

/// `margbus/actuator`.
pub fn open_actuator(node: &Node<ipc::Service>) -> Result<Topic<ActuatorCommand>, OpenError> {
    open_topic(node, ACTUATOR_SERVICE, 0)
}

/// An error opening a margbus service, with what to do about it.
#[derive(Debug)]
pub struct OpenError(pub String);

impl fmt::Display for OpenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for OpenError {}

/// iceoryx2 configuration for a margbus domain: processes of one domain share services,
/// processes of different domains never see each other (tests, side-by-side deployments).
/// The domain becomes the prefix of every shared-memory file (`/dev/shm/margbus_<domain>_…`).
pub fn config_for_domain(domain: &str) -> Result<Config, OpenError> {
    let mut cfg = Config::global_config().clone();
    let prefix = format!("mb_{domain}_");
    cfg.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| {
        OpenError(format!(
            "invalid domain `{domain}` (letters, digits, _ and -, short): {e:?}"
        ))
    })?;
    Ok(cfg)
}

/// An iceoryx2 configuration file (TOML) that puts iceoryx2's own tools (`iox2 service
/// list`, `iox2 service details`, `iox2 service subscribe`) and any stock iceoryx2
/// application in margbus domain `domain`: they read it from `./config/iceoryx2.toml`,
/// `~/.config/iceoryx2/iceoryx2.toml` or `/etc/iceoryx2/iceoryx2.toml`. Only the prefix
/// differs from iceoryx2's defaults, which margbus uses otherwise.
pub fn iceoryx2_toml(domain: &str) -> Result<String, OpenError> {
    config_for_domain(domain)?;
    Ok(format!(
        "# iceoryx2 configuration for margbus domain `{domain}` (see margbus docs/bridges.md)\n\
         [global]\nprefix = \"mb_{domain}_\"\n"
    ))
}

/// The directory whose `flock` orders a domain's clean-up and node creation: a node is
/// created under a shared lock on it, and the last process out of a domain removes what the
/// domain left under an exclusive one (margbus-runtime's `leave_domain`), so the clean-up
/// never removes the node counter under a node being created. (Best effort: a plug-in that
/// creates its nodes without [`node`] is not ordered.)
pub const DOMAIN_LOCK_DIR: &str = "/dev/shm";

/// A node in `domain`, with iceoryx2's SIGINT/SIGTERM handling; dead nodes' resources
/// (a crashed process's) are cleaned up on the way in.
pub fn node(domain: &str, name: &str) -> Result<Node<ipc::Service>, OpenError> {
    let cfg = config_for_domain(domain)?;
    // held until the node exists (see DOMAIN_LOCK_DIR); without /dev/shm there is nothing
    // to order
    let lock = std::fs::File::open(DOMAIN_LOCK_DIR).ok();
    if let Some(l) = &lock {
        let _ = l.lock_shared();
    }
    let node = NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|e| OpenError(format!("node name `{name}`: {e:?}")))?)
        .config(&cfg)
        .create::<ipc::Service>()
        .map_err(|e| {
            let s = format!("{e:?}");
            let hint = if s.contains("Permission") {
                PERMISSION_HINT.to_string()
            } else {
                root_path_denied(&cfg).unwrap_or_default()
            };
            OpenError(format!(
                "cannot create iceoryx2 node `{name}` in domain `{domain}`: {s}{hint}"
            ))
        })?;
    drop(lock);
    let _ = node.try_cleanup_dead_nodes();
    Ok(node)
}

/// Why a node cannot be created when iceoryx2 only says `InternalError`: the root path
/// (`/tmp/iceoryx2`) exists but belongs to another user.
fn root_path_denied(cfg: &Config) -> Option<String> {
    use std::os::unix::fs::MetadataExt;
    let root = cfg.global.root_path().to_string();
    let md = std::fs::metadata(&root).ok()?;
    // can this user create a file there? (std only: no libc access(2) in the payload crate)
    let probe = std::path::Path::new(&root).join(format!(".margbus-probe-{}", std::process::id()));
    let ok = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .map(|_| std::fs::remove_file(&probe))
        .is_ok();
    (!ok).then(|| {
        format!(
            ": permission denied on iceoryx2's root path {root} (owner uid {}, mode {:o}); \
             run every margbus process as the same service user",
            md.uid(),
            md.mode() & 0o7777
        )
    })
}

const PERMISSION_HINT: &str = ": permission denied (iceoryx2 segments belong to the user that \
created them; run every margbus process as the same service user)";

fn verifier() -> AttributeVerifier {
    let key = |k: &str| AttributeKey::try_from(k).expect("static key fits");
    let val = |v: &str| AttributeValue::try_from(v).expect("static value fits");
    AttributeVerifier::new()
        .require(
            &key(ATTR_PAYLOAD_VERSION),
            &val(&PAYLOAD_VERSION.to_string()),
        )
        .and_then(|v| v.require(&key(ATTR_FRAME), &val(FRAME)))
        .expect("two attributes fit")
}

fn explain<E: fmt::Debug>(what: &str, e: E) -> OpenError {
    let s = format!("{e:?}");
    let hint = if s.contains("IncompatibleAttributes") || s.contains("IncompatibleTypes") {
        format!(
            ": the service exists with another payload version or layout (this process speaks \
             {ATTR_PAYLOAD_VERSION} = {PAYLOAD_VERSION}); stop the other processes or rebuild them from the same margbus version"
        )
    } else if s.contains("Permission") {
        PERMISSION_HINT.to_string()
    } else {
        String::new()
    };
    OpenError(format!("cannot open `{what}`: {s}{hint}"))
}

/// The publish-subscribe and event services of one margbus topic.
pub struct Topic<T: core::fmt::Debug + ZeroCopySend + 'static> {
    /// The publish-subscribe service (payload `T`).
    pub pubsub: publish_subscribe::PortFactory<ipc::Service, T, ()>,
    /// The event service of the same name, notified after every sample.
    pub event: event::PortFactory<ipc::Service>,
    /// The service name (`margbus/marg`, `margbus/attitude/<name>`, …).
    pub name: String,
    /// The domain's configuration (to name the process that writes the topic).
    cfg: Config,
}

type Port<P> = Result<P, OpenError>;

impl<T: core::fmt::Debug + ZeroCopySend + 'static> Topic<T> {
    /// A subscriber with the margbus buffer (1 s at 2 kHz) that starts with the next sample.
    pub fn subscriber(&self) -> Port<iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>> {
        self.subscriber_with_history(0)
    }

    /// A subscriber that is also handed the last `history` samples the publisher sent before
    /// it connected (at most the service's history size: [`MARG_HISTORY`] on `margbus/marg`,
    /// 0 elsewhere). A restarted estimator uses them for a warm start.
    pub fn subscriber_with_history(
        &self,
        history: usize,
    ) -> Port<iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>> {
        self.pubsub
            .subscriber_builder()
            .buffer_size(SUBSCRIBER_BUFFER)
            .history_request(history)
            .create()
            .map_err(|e| OpenError(format!("cannot subscribe to {}: {e:?}", self.name)))
    }

    /// The topic's publisher. A topic has one writer ([`MAX_PUBLISHERS`]): while another
    /// process writes it, this is refused with an error that names that process. A writer
    /// that died (SIGKILL) is no obstacle: [`node`] removed what it left on the way in.
    pub fn publisher(&self) -> Port<iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>> {
        use iceoryx2::port::publisher::PublisherCreateError;
        self.pubsub.publisher_builder().create().map_err(|e| {
            if matches!(e, PublisherCreateError::ExceedsMaxSupportedPublishers) {
                OpenError(format!(
                    "{} already has its writer: {}. A topic has one writer (a second ingest, \
                     or a second estimator of the same name, in this domain?): stop that \
                     process first, or use another --domain",
                    self.name,
                    self.writers().join(", ")
                ))
            } else {
                OpenError(format!("cannot publish on {}: {e:?}", self.name))
            }
        })
    }

    /// The publisher `id` is connected to this topic.
    pub fn has_publisher(&self, id: iceoryx2::identifiers::UniquePublisherId) -> bool {
        use iceoryx2::service::port_factory::PortFactory;
        let mut found = false;
        self.pubsub.dynamic_config().list_publishers(|d| {
            found = d.publisher_id == id;
            if found {
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        });
        found
    }

    /// The processes that write this topic now, as `margbus-ingest (pid 1234)`.
    pub fn writers(&self) -> Vec<String> {
        use iceoryx2::node::NodeView;
        use iceoryx2::service::port_factory::PortFactory;
        let mut ids = Vec::new();
        self.pubsub.dynamic_config().list_publishers(|d| {
            ids.push(d.node_id);
            CallbackProgression::Continue
        });
        let mut found = Vec::new();
        let _ = Node::<ipc::Service>::list(&self.cfg, |state| {
            let (view_id, details, alive) = match &state {
                NodeState::Alive(v) => (*v.id(), v.details().clone(), true),
                NodeState::Dead(v) => (*v.id(), v.details().clone(), false),
                _ => return CallbackProgression::Continue,
            };
            if ids.contains(&view_id) {
                let who = details.map_or_else(
                    || "a process".to_string(),
                    |d| format!("{} (pid {})", d.name().as_str(), d.process_id().value()),
                );
                found.push(if alive {
                    who
                } else {
                    format!("{who}, dead, not yet cleaned up")
                });
            }
            CallbackProgression::Continue
        });
        if found.is_empty() {
            found.push("a process of another margbus build".into());
        }
        found
    }

    /// A listener on the topic's sample event.
    pub fn listener(&self) -> Port<iceoryx2::port::listener::Listener<ipc::Service>> {
        self.event
            .listener_builder()
            .create()
            .map_err(|e| OpenError(format!("cannot listen on {}: {e:?}", self.name)))
    }

    /// A notifier on the topic's sample event (notify [`sample_event`] after each sample).
    pub fn notifier(&self) -> Port<iceoryx2::port::notifier::Notifier<ipc::Service>> {
        self.event
            .notifier_builder()
            .create()
            .map_err(|e| OpenError(format!("cannot notify on {}: {e:?}", self.name)))
    }

    /// Subscribers connected now.
    pub fn subscribers(&self) -> usize {
        use iceoryx2::service::port_factory::PortFactory;
        self.pubsub.dynamic_config().number_of_subscribers()
    }
}

fn open_topic<T: core::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
    history: usize,
) -> Result<Topic<T>, OpenError> {
    let sn: ServiceName = name
        .try_into()
        .map_err(|e| OpenError(format!("service name `{name}`: {e:?}")))?;
    let pubsub = node
        .service_builder(&sn)
        .publish_subscribe::<T>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .history_size(history)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_publishers(MAX_PUBLISHERS)
        .max_nodes(MAX_NODES)
        .open_or_create_with_attributes(&verifier())
        .map_err(|e| explain(name, e))?;
    let event = node
        .service_builder(&sn)
        .event()
        .max_nodes(MAX_NODES)
        .max_listeners(MAX_SUBSCRIBERS)
        .max_notifiers(MAX_PUBLISHERS)
        .open_or_create_with_attributes(&verifier())
        .map_err(|e| explain(name, e))?;
    Ok(Topic {
        pubsub,
        event,
        name: name.to_string(),
        cfg: node.config().clone(),
    })
}

/// `margbus/marg`.
pub fn open_marg(node: &Node<ipc::Service>) -> Result<Topic<MargSample>, OpenError> {
    open_topic(node, MARG_SERVICE, MARG_HISTORY)
}

/// `margbus/attitude/<estimator>`.
pub fn open_attitude(
    node: &Node<ipc::Service>,
    estimator: &str,
) -> Result<Topic<Attitude>, OpenError> {
    open_topic(node, &format!("{ATTITUDE_SERVICE_PREFIX}{estimator}"), 0)
}

/// The event id every publisher notifies after a sample.
pub fn sample_event() -> EventId {
    EventId::new(EVENT_SAMPLE)
}

/// What a reader does about a second writer on its topic, which the one-writer rule prevents
/// but an old build or a plug-in that ignores it can still cause: the samples of a publisher
/// other than the stream's own are counted (and said once on stderr). A new publisher
/// becomes the stream's own when it starts a stream (`STREAM_START`) or when the old one is
/// no longer connected to the topic (a writer that died and was restarted: the dead node was
/// cleaned up before its successor could publish).
#[derive(Debug, Default)]
pub struct WriterCheck {
    current: Option<iceoryx2::identifiers::UniquePublisherId>,
    /// Samples from a publisher that is not the stream's.
    pub foreign: u64,
    warned: bool,
}

impl WriterCheck {
    /// `true` when the sample, sent by `publisher` on `topic`, is from the stream's writer.
    pub fn check<T: core::fmt::Debug + ZeroCopySend + 'static>(
        &mut self,
        who: &str,
        topic: &Topic<T>,
        publisher: iceoryx2::identifiers::UniquePublisherId,
        stream_start: bool,
    ) -> bool {
        match self.current {
            Some(p) if p == publisher => true,
            Some(p) if !stream_start && topic.has_publisher(p) => {
                self.foreign += 1;
                if !self.warned {
                    self.warned = true;
                    eprintln!(
                        "{who}: two writers on {}: samples of a second publisher are \
                         interleaved with the stream (skipped and counted; a topic has one \
                         writer)",
                        topic.name
                    );
                }
                false
            }
            _ => {
                self.current = Some(publisher);
                true
            }
        }
    }
}
