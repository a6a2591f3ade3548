//! Opening gazecal's iceoryx2 nodes and services the way every process must.

use anyhow::{Context, Result};
use core::fmt::Debug;
use gazecal_ipc_types::qos;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

/// A node of the inter-process service variant used by every gazecal process.
pub type IpcNode = Node<ipc::Service>;
/// An opened publish-subscribe service of payload `T`.
pub type PubSubService<T> = publish_subscribe::PortFactory<ipc::Service, T, ()>;
/// An opened event service.
pub type EventService = event::PortFactory<ipc::Service>;

/// The configuration every client uses: iceoryx2's defaults, given explicitly so that no
/// config file is looked up (and no "No config file was loaded" warning is printed).
pub fn config() -> Config {
    Config::default()
}

/// Creates a node named `name` (shown by iceoryx2's tools) with [`config`]. Creating a node also
/// cleans up the resources of dead nodes.
pub fn node(name: &str) -> Result<IpcNode> {
    let node_name: NodeName = name
        .try_into()
        .with_context(|| format!("invalid iceoryx2 node name {name:?}"))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&config())
        .create::<ipc::Service>()
        .with_context(|| format!("cannot create iceoryx2 node {name:?}"))
}

fn service_name(name: &str) -> Result<ServiceName> {
    name.try_into()
        .with_context(|| format!("invalid iceoryx2 service name {name:?}"))
}

/// Opens (or creates) the publish-subscribe service `name` of payload `T` with the shared QoS
/// `qos` (one of the [`gazecal_ipc_types::qos`] constants).
pub fn pub_sub<T>(node: &IpcNode, name: &str, qos: &qos::PubSub) -> Result<PubSubService<T>>
where
    T: Debug + ZeroCopySend + 'static,
{
    qos.apply(
        node.service_builder(&service_name(name)?)
            .publish_subscribe::<T>(),
    )
    .open_or_create()
    .with_context(|| format!("cannot open or create publish-subscribe service {name:?}"))
}

/// Opens (or creates) the event service `name` (same name as the pub/sub service whose
/// wake-ups it carries) with the shared event QoS ([`qos::event_service`]), as the service does.
pub fn event(node: &IpcNode, name: &str) -> Result<EventService> {
    qos::event_service(node.service_builder(&service_name(name)?).event())
        .open_or_create()
        .with_context(|| format!("cannot open or create event service {name:?}"))
}

/// True when a service named `name` with messaging pattern `pattern` exists in shared memory.
pub fn exists(name: &str, pattern: MessagingPattern) -> Result<bool> {
    <ipc::Service as Service>::does_exist(&service_name(name)?, &config(), pattern)
        .with_context(|| format!("cannot look up service {name:?}"))
}

/// The names of every existing service (any pattern) whose name starts with `prefix`, e.g. to
/// check that a test left nothing behind.
pub fn services_with_prefix(prefix: &str) -> Result<Vec<String>> {
    let mut found = Vec::new();
    <ipc::Service as Service>::list(&config(), |details| {
        let name = details.static_details.name().as_str();
        if name.starts_with(prefix) {
            found.push(format!(
                "{name} ({:?})",
                details.static_details.messaging_pattern()
            ));
        }
        CallbackProgression::Continue
    })
    .context("cannot list iceoryx2 services")?;
    Ok(found)
}
