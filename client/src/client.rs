//! The Rust client: connect, predict (blocking) and submit/poll (non-blocking).

use std::mem::ManuallyDrop;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use lanecast_schema::{
    Prediction, RequestHeader, ResponseHeader, ResponseStatus, VehicleGroup, MAX_QUEUE_GROUPS,
    PROTOCOL_VERSION,
};

use crate::config::ClientConfig;
use crate::connection::{create_node, Connection, InFlight};
use crate::error::{ClientError, Unserved};
use crate::protocol::{IoxResponse, Ipc};

/// How often a blocked wait wakes up to look after the connection.
const BLOCK_SLICE: Duration = Duration::from_millis(10);
/// The shortest blocking wait on the listener (see [`block`]).
const MIN_BLOCK: Duration = Duration::from_millis(1);

/// Handle of a submitted request, to [`Client::poll`] or [`Client::wait`] on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Ticket(pub u64);

/// A response read in place from shared memory: one [`Prediction`] per requested group, in
/// request order. Dereferences to `[Prediction]`; the memory is released when it is dropped.
#[derive(Debug)]
pub struct ResponseView {
    response: IoxResponse,
}

impl ResponseView {
    pub fn header(&self) -> &ResponseHeader {
        self.response.user_header()
    }

    pub fn predictions(&self) -> &[Prediction] {
        self.response.payload()
    }

    pub fn request_id(&self) -> u64 {
        self.header().request_id
    }
}

impl std::ops::Deref for ResponseView {
    type Target = [Prediction];
    fn deref(&self) -> &[Prediction] {
        self.predictions()
    }
}

/// A connection to `lanecastd`. Not `Send` (iceoryx2 ports are not): one client per thread.
///
/// After the daemon restarts, the same client works again. A waiting call notices within about
/// 10 ms that the daemon it sent to has exited or was replaced and fails at once with
/// [`ClientError::NoDaemon`] instead of waiting out its timeout; the next call connects anew.
pub struct Client {
    config: ClientConfig,
    conn: Option<Connection>,
    /// Dropped after `conn` by `Drop`, and only in the process that connected.
    node: ManuallyDrop<Node<Ipc>>,
    next_ticket: u64,
    /// The process that connected. A child forked from it shares the mappings of its ports and
    /// must neither use nor release them: that would corrupt the parent's.
    pid: u32,
}

impl Drop for Client {
    fn drop(&mut self) {
        if std::process::id() == self.pid {
            self.conn = None;
            // SAFETY: the node is dropped once, here, after the ports made from it.
            unsafe { ManuallyDrop::drop(&mut self.node) }
        } else {
            std::mem::forget(self.conn.take());
        }
    }
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client")
            .field("config", &self.config)
            .field("connected", &self.conn.is_some())
            .field("next_ticket", &self.next_ticket)
            .finish()
    }
}

impl Client {
    /// Connects to the daemon serving `config.service`; fails with [`ClientError::NoDaemon`]
    /// when none does.
    pub fn connect(config: ClientConfig) -> Result<Self, ClientError> {
        crate::config::check_service(&config.service)?;
        if config.max_groups_per_request > MAX_QUEUE_GROUPS {
            return Err(ClientError::BadRequest(format!(
                "max groups per request {}: a daemon serves at most {MAX_QUEUE_GROUPS} groups per request",
                config.max_groups_per_request
            )));
        }
        let node = create_node(&config.service, config.iceoryx2_config.as_deref())?;
        let conn = Connection::open(&config, &node)?;
        Ok(Self {
            config,
            conn: Some(conn),
            node: ManuallyDrop::new(node),
            next_ticket: 1,
            pid: std::process::id(),
        })
    }

    pub fn config(&self) -> &ClientConfig {
        &self.config
    }

    /// Whether the client currently holds a connection (it reconnects lazily).
    pub fn is_connected(&self) -> bool {
        self.conn.is_some()
    }

    /// The connection, made anew when there is none or its daemon is gone (requests still in
    /// flight to a gone daemon are dropped: their waits fail with `NoDaemon`).
    fn connection(&mut self) -> Result<&mut Connection, ClientError> {
        self.same_process()?;
        if self.conn.as_mut().is_some_and(|c| c.daemon_gone(false).is_some()) {
            self.conn = None;
        }
        let conn = match self.conn.take() {
            Some(conn) => conn,
            None => Connection::open(&self.config, &self.node)?,
        };
        Ok(self.conn.insert(conn))
    }

    /// Refuses a client used in a child forked after it connected.
    fn same_process(&self) -> Result<(), ClientError> {
        match std::process::id() {
            pid if pid == self.pid => Ok(()),
            _ => Err(ClientError::Forked { parent: self.pid }),
        }
    }

    /// Drops the connection because its daemon is gone, as the error for a request in flight.
    fn daemon_gone(&mut self, reason: Unserved) -> ClientError {
        self.conn = None;
        ClientError::NoDaemon { service: self.config.service.clone(), reason }
    }

    /// Sends `groups` and waits up to `timeout` for their predictions.
    ///
    /// The groups are written straight into the loaned shared-memory request and the
    /// predictions are read in place from the returned view.
    pub fn predict(
        &mut self,
        groups: &[VehicleGroup],
        timeout: Duration,
    ) -> Result<ResponseView, ClientError> {
        let ticket = self.submit(groups)?;
        let answer = self.wait(ticket, timeout);
        if answer.is_err() {
            self.cancel(ticket);
        }
        answer
    }

    /// Sends `groups` without waiting; pair with [`Client::poll`] or [`Client::wait`].
    pub fn submit(&mut self, groups: &[VehicleGroup]) -> Result<Ticket, ClientError> {
        self.submit_raw(groups.len(), |i| groups[i], |_, _| {})
    }

    /// Like [`Client::submit`], but `fill(i, group)` writes group `i` directly into shared
    /// memory (each slot starts as `VehicleGroup::default()`).
    pub fn submit_with(
        &mut self,
        n_groups: usize,
        fill: impl FnMut(usize, &mut VehicleGroup),
    ) -> Result<Ticket, ClientError> {
        self.submit_raw(n_groups, |_| VehicleGroup::default(), fill)
    }

    fn submit_raw(
        &mut self,
        n_groups: usize,
        init: impl FnMut(usize) -> VehicleGroup,
        mut fill: impl FnMut(usize, &mut VehicleGroup),
    ) -> Result<Ticket, ClientError> {
        let max = self.config.max_groups_per_request;
        if n_groups == 0 || n_groups > max {
            return Err(ClientError::BadRequest(format!(
                "{n_groups} groups in one request; this client allows 1 to {max} (its max groups per \
                 request: ClientConfig::max_groups_per_request, lanecast_connect's max_groups)"
            )));
        }
        let ticket = self.next_ticket;
        let budget_ns = self.config.budget.as_nanos().min(u64::MAX as u128) as u64;
        let max_in_flight = self.config.max_in_flight;
        let conn = self.connection()?;
        if conn.in_flight.len() >= max_in_flight {
            return Err(ClientError::Limit {
                message: format!(
                    "{max_in_flight} requests already in flight: poll them first or raise \
                     ClientConfig::max_in_flight"
                ),
                cause: None,
            });
        }
        let result = (|| {
            let request = conn.client.loan_slice_uninit(n_groups).map_err(|e| match e {
                iceoryx2::port::LoanError::ExceedsMaxLoans | iceoryx2::port::LoanError::OutOfMemory => {
                    ClientError::limit("loaning a request failed: too many requests in flight", e)
                }
                e => ClientError::transport("loaning a request", e),
            })?;
            let mut request = request.write_from_fn(init);
            for (i, slot) in request.payload_mut().iter_mut().enumerate() {
                fill(i, slot);
            }
            *request.user_header_mut() = RequestHeader {
                protocol_version: PROTOCOL_VERSION,
                reserved: 0,
                request_id: ticket,
                budget_ns,
            };
            let pending = request.send().map_err(|e| match e {
                e @ iceoryx2::port::client::RequestSendError::ExceedsMaxActiveRequests => ClientError::limit(
                    "the daemon's max_requests_per_client is reached: poll responses first",
                    e,
                ),
                e => ClientError::transport("sending a request", e),
            })?;
            if pending.number_of_server_connections() == 0 {
                return Err(ClientError::NoDaemon { service: String::new(), reason: Unserved::Unreached });
            }
            conn.waker.notify().map_err(|e| ClientError::transport("waking the daemon", e))?;
            conn.in_flight.push_back(InFlight { ticket, n_groups, pending });
            Ok(())
        })();
        match result {
            Ok(()) => {
                self.next_ticket += 1;
                Ok(Ticket(ticket))
            }
            Err(ClientError::NoDaemon { reason, .. }) => {
                self.conn = None;
                Err(ClientError::NoDaemon { service: self.config.service.clone(), reason })
            }
            Err(e @ ClientError::Transport { .. }) => {
                self.conn = None;
                Err(e)
            }
            Err(e) => Err(e),
        }
    }

    /// Non-blocking: the response of `ticket` if it has arrived.
    pub fn poll(&mut self, ticket: Ticket) -> Result<Option<ResponseView>, ClientError> {
        self.same_process()?;
        let conn = self.conn.as_mut().ok_or(ClientError::UnknownTicket(ticket.0))?;
        let idx = conn
            .in_flight
            .iter()
            .position(|f| f.ticket == ticket.0)
            .ok_or(ClientError::UnknownTicket(ticket.0))?;
        let received = conn.in_flight[idx].pending.receive();
        match received {
            Ok(Some(response)) => {
                let n_groups = conn.in_flight[idx].n_groups;
                conn.in_flight.remove(idx);
                check_response(response, ticket.0, n_groups).map(Some)
            }
            Ok(None) => match conn.daemon_gone(false) {
                None => Ok(None),
                Some(reason) => Err(self.daemon_gone(reason)),
            },
            Err(e) => {
                self.conn = None;
                Err(ClientError::transport("receiving a response", e))
            }
        }
    }

    /// Waits up to `timeout` for the response of `ticket`, with the configured wait strategy.
    /// On a timeout the request is forgotten; on [`ClientError::Interrupted`] it stays in flight.
    pub fn wait(&mut self, ticket: Ticket, timeout: Duration) -> Result<ResponseView, ClientError> {
        self.wait_interruptible(ticket, timeout, || false)
    }

    /// [`Client::wait`] that asks `interrupted` about every 10 ms whether to stop: then it
    /// fails with [`ClientError::Interrupted`] and the request stays in flight. For callers
    /// with signals of their own to check, such as Python's Ctrl-C.
    pub fn wait_interruptible(
        &mut self,
        ticket: Ticket,
        timeout: Duration,
        mut interrupted: impl FnMut() -> bool,
    ) -> Result<ResponseView, ClientError> {
        let start = Instant::now();
        let spin_budget = self.config.wait.spin_budget();
        let mut asked = start;
        loop {
            if let Some(view) = self.poll(ticket)? {
                return Ok(view);
            }
            let elapsed = start.elapsed();
            if elapsed >= timeout {
                return Err(self.timed_out(ticket, timeout));
            }
            if asked.elapsed() >= BLOCK_SLICE {
                asked = Instant::now();
                if interrupted() {
                    return Err(ClientError::Interrupted);
                }
            }
            let spinning = match spin_budget {
                None => true,
                Some(budget) => elapsed < budget,
            };
            let conn = self.conn.as_ref().ok_or(ClientError::UnknownTicket(ticket.0))?;
            if spinning {
                // Drain wake-ups so a later blocking wait does not return at once for nothing.
                let _ = conn.listener.try_wait(|_| {});
                std::hint::spin_loop();
                std::thread::yield_now();
            } else {
                block(&conn.listener, (timeout - elapsed).min(BLOCK_SLICE))?;
            }
        }
    }

    /// Blocks until the daemon signals that a response of this client may be ready, or
    /// `timeout` (at most 10 ms) passes; then [`Client::poll`] the tickets. For loops that keep
    /// several requests in flight.
    pub fn wait_any(&mut self, timeout: Duration) -> Result<(), ClientError> {
        self.same_process()?;
        let Some(conn) = self.conn.as_ref() else { return Ok(()) };
        block(&conn.listener, timeout.min(BLOCK_SLICE))
    }

    fn timed_out(&mut self, ticket: Ticket, timeout: Duration) -> ClientError {
        let service = self.config.service.clone();
        let Some(conn) = self.conn.as_mut() else { return ClientError::UnknownTicket(ticket.0) };
        conn.in_flight.retain(|f| f.ticket != ticket.0);
        match conn.daemon_gone(true) {
            None => ClientError::Timeout { service, timeout },
            Some(reason) => self.daemon_gone(reason),
        }
    }

    /// Forgets a submitted request whose answer is no longer wanted.
    pub fn cancel(&mut self, ticket: Ticket) {
        if self.same_process().is_err() {
            return;
        }
        if let Some(conn) = self.conn.as_mut() {
            conn.in_flight.retain(|f| f.ticket != ticket.0);
        }
    }

    /// Requests submitted and not yet answered.
    pub fn in_flight(&self) -> usize {
        self.conn.as_ref().map_or(0, |c| c.in_flight.len())
    }
}

/// Blocks on the listener for up to `slice`. iceoryx2 turns a wait shorter than a microsecond
/// into a zero `SO_RCVTIMEO`, which the kernel reads as no timeout at all, so a slice under
/// [`MIN_BLOCK`] only looks for what has arrived.
fn block(listener: &Listener<Ipc>, slice: Duration) -> Result<(), ClientError> {
    match slice < MIN_BLOCK {
        true => listener.try_wait(|_| {}).map(|_| ()).map_err(waiting),
        false => listener.timed_wait(|_| {}, slice).map(|_| ()).map_err(waiting),
    }
}

/// A failed wait on the response listener: a signal, or a transport error.
fn waiting(e: iceoryx2::port::listener::ListenerWaitError) -> ClientError {
    match e {
        iceoryx2::port::listener::ListenerWaitError::InterruptSignal => ClientError::Interrupted,
        e => ClientError::transport("waiting for a response", e),
    }
}

fn check_response(response: IoxResponse, ticket: u64, n_groups: usize) -> Result<ResponseView, ClientError> {
    let header = *response.user_header();
    if header.status != ResponseStatus::Ok as u32 {
        let detail = match header.status {
            s if s == ResponseStatus::ProtocolMismatch as u32 => {
                format!(
                    "protocol version mismatch: client {PROTOCOL_VERSION}, daemon {}",
                    header.protocol_version
                )
            }
            s if s == ResponseStatus::TooManyGroups as u32 => {
                format!("{n_groups} groups exceed the daemon's max_groups_per_request")
            }
            s if s == ResponseStatus::Malformed as u32 => {
                "the request's element count does not fit its shared-memory chunk".into()
            }
            _ => "unknown status".into(),
        };
        return Err(ClientError::Rejected { status: header.status, detail });
    }
    if header.request_id != ticket || response.payload().len() != n_groups {
        return Err(ClientError::Mismatch {
            id: header.request_id,
            want_id: ticket,
            len: response.payload().len(),
            want_len: n_groups,
        });
    }
    Ok(ResponseView { response })
}
