//! Connecting the ports before the start ([`crate::protocol::ToChild::Connect`]), so that the
//! first steps do not pay iceoryx2's lazy set-up.

use iceoryx2::port::update_connections::UpdateConnections;

use super::{IpcError, IpcErrorKind, TopicPublisher, TopicSubscriber};
use crate::wire::msg::Message;

impl<T: Message> TopicPublisher<T> {
    /// Connects this publisher to every subscriber and its notifier to every listener the
    /// topic has now (shared-memory connections, data segments, event sockets), which the first
    /// send and notify would otherwise do in the loop. Called before the start
    /// ([`crate::protocol::ToChild::Connect`]): with M robots that set-up is the first steps'
    /// largest cost.
    pub fn connect(&self) -> Result<(), IpcError> {
        self.update_connections()?;
        self.notifier
            .update_connections()
            .map_err(|e| self.err(IpcErrorKind::Notify, "connecting the listeners", e))?;
        self.subscriber_ids(&mut self.served.borrow_mut());
        Ok(())
    }
}

impl<T: Message> TopicSubscriber<T> {
    /// Connects this subscriber to every publisher the topic has now (it maps their data
    /// segments), which the first receive would otherwise do in the loop (see
    /// [`TopicPublisher::connect`]).
    pub fn connect(&self) -> Result<(), IpcError> {
        self.subscriber
            .update_connections()
            .map_err(|e| self.err(IpcErrorKind::Receive, "connecting the publishers", e))
    }
}
