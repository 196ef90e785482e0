//! The goal queryable of the design card's proposer service: on `unidex/<run>/goals`
//! ([`Keys::goals`]) a [`GoalQuery`] (an object's surface cloud, K) is answered with a
//! [`GoalReply`] of K grasps from the [`Proposer`]. A query that does not decode, or that the
//! models fail on, gets an error reply naming why and is counted; the service keeps serving. Queries are answered by
//! `workers` threads at once.

use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use nalgebra::{Point3, UnitQuaternion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use unidex_common::msg::{GoalQuery, GoalReply, Keys};
use zenoh::Wait;
use zenoh::query::Query;

use crate::ProposerError;
use crate::propose::Proposer;

/// What a serving run did.
#[derive(Debug, Default)]
pub struct ServeStats {
    /// Queries answered with grasps.
    pub answered: AtomicU64,
    /// Queries refused with an error reply (undecodable, foreign, out of bounds, or failed).
    pub refused: AtomicU64,
}

/// Serves goals on `session` until `stop` is set.
pub fn serve(
    session: &zenoh::Session,
    keys: &Keys,
    proposer: &Proposer,
    workers: usize,
    stop: &AtomicBool,
    stats: &ServeStats,
) -> Result<(), ProposerError> {
    let key = keys.goals();
    let transport = |e: zenoh::Error| ProposerError::Transport(format!("{key}: {e}"));
    let queryable = session.declare_queryable(&key).wait().map_err(transport)?;
    tracing::info!(key = %key, workers, "serving goals");
    std::thread::scope(|scope| {
        for _ in 0..workers.max(1) {
            scope.spawn(|| {
                while !stop.load(Ordering::Relaxed) {
                    match queryable.recv_timeout(Duration::from_millis(100)) {
                        Ok(Some(query)) => answer(&query, &key, proposer, stats),
                        Ok(None) => {}
                        Err(e) => {
                            tracing::warn!(error = %e, "the goal queryable closed");
                            break;
                        }
                    }
                }
            });
        }
    });
    Ok(())
}

fn answer(query: &Query, key: &str, proposer: &Proposer, stats: &ServeStats) {
    let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
    // Proposing reads the models and writes nothing, so a panic on one query's input leaves
    // them as they were: it is answered as an error and the worker serves on.
    let outcome =
        std::panic::catch_unwind(AssertUnwindSafe(|| propose(&bytes, proposer))).unwrap_or_else(|panic| {
            let why = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| (*s).to_owned()));
            Err(ProposerError::Query(format!("the proposer failed on it: {}", why.unwrap_or_default())))
        });
    match outcome {
        Ok(reply) => {
            stats.answered.fetch_add(1, Ordering::Relaxed);
            if let Err(e) = query.reply(key, reply).wait() {
                tracing::warn!(error = %e, "a goal reply could not be sent");
            }
        }
        Err(why) => {
            stats.refused.fetch_add(1, Ordering::Relaxed);
            tracing::warn!(error = %why, bytes = bytes.len(), "goal query refused");
            if let Err(e) = query.reply_err(why.to_string()).wait() {
                tracing::warn!(error = %e, "an error reply could not be sent");
            }
        }
    }
}

fn propose(bytes: &[u8], proposer: &Proposer) -> Result<Vec<u8>, ProposerError> {
    let query = GoalQuery::decode(bytes).map_err(|e| ProposerError::Query(e.to_string()))?;
    let surface: Vec<Point3<f32>> = query.points.iter().map(|&[x, y, z]| Point3::new(x, y, z)).collect();
    let rng = &mut ChaCha8Rng::from_rng(&mut rand::rng());
    let grasps = proposer.propose(&surface, query.k, rng)?;
    let reply = GoalReply {
        translation: grasps.iter().map(|g| g.translation.into()).collect(),
        rotation: grasps
            .iter()
            .map(|g| {
                let q = UnitQuaternion::from_rotation_matrix(&g.rotation);
                [q.w, q.i, q.j, q.k]
            })
            .collect(),
        joints: grasps.iter().map(|g| g.joints.clone()).collect(),
        log_prob: grasps.iter().map(|g| g.log_prob).collect(),
    };
    reply.encode().map_err(|e| ProposerError::Query(format!("the reply: {e}")))
}
