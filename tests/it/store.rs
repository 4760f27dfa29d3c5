//! The store conformance suite: one set of queue semantics, run on both backends
//! (embedded SQLite always; PostgreSQL when `QUADSIM_TEST_PG_URL` is set). Claims are
//! exclusive under concurrent claimers, leases expire and fence their stale holders,
//! attempts are bounded, cancel/release/delete/idempotency/pagination behave the same, and
//! a batch's children are claimed and settled in chunks under one lease.

use std::collections::HashSet;
use std::time::Duration;

use quadsim::store::{
    Completion, Idempotency, Inserted, JobKind, JobState, Keep, ListQuery, NewJob, Settle, Store,
    StoreOptions,
};
use serde_json::json;

use crate::support::{Backend, on_both_stores, open_store};

fn run_job(id: &str, name: &str) -> NewJob {
    NewJob {
        id: id.to_string(),
        kind: JobKind::Run,
        parent_id: None,
        owner: None,
        name: name.to_string(),
        spec: format!("{{\"name\":\"{name}\"}}"),
        spec_hash: "0".to_string(),
        label: None,
        position: 0,
        keep: Keep::Samples,
        failed: None,
    }
}

fn new_id() -> String {
    uuid::Uuid::now_v7().to_string()
}

/// Short leases so expiry is testable in well under a second.
fn quick() -> StoreOptions {
    StoreOptions {
        lease: Duration::from_millis(300),
        max_attempts: 2,
        disk_reserve_bytes: 0,
    }
}

async fn store(backend: Backend, test: &str) -> Store {
    open_store(backend, test, quick())
        .await
        .expect("the caller checked the backend is configured")
}

fn completion(bytes: &[u8]) -> Completion {
    Completion {
        outcome: "completed".to_string(),
        summary: json!({"outcome": "completed"}),
        result: Some((bytes.to_vec(), "e".to_string())),
    }
}

async fn concurrent_claimers_take_each_job_exactly_once(backend: Backend) {
    let s = store(backend, "conf-claims").await;
    let jobs: Vec<NewJob> = (0..200)
        .map(|i| run_job(&new_id(), &format!("j{i}")))
        .collect();
    // One insert per job, as 200 separate submissions would be.
    for j in &jobs {
        assert!(matches!(
            s.insert(std::slice::from_ref(j), None, i64::MAX)
                .await
                .unwrap(),
            Inserted::Created(_)
        ));
    }
    let mut tasks = Vec::new();
    for w in 0..8 {
        let s = s.clone();
        tasks.push(tokio::spawn(async move {
            let mut got = Vec::new();
            while let Some(c) = s.claim(&format!("w{w}")).await.unwrap() {
                got.push(c.job.id);
            }
            got
        }));
    }
    let mut all = Vec::new();
    for t in tasks {
        all.extend(t.await.unwrap());
    }
    let unique: HashSet<&String> = all.iter().collect();
    assert_eq!(all.len(), 200, "every job claimed once, none twice");
    assert_eq!(unique.len(), 200);
    assert_eq!(s.queue_depth().await.unwrap(), 0);
    let counts = s.counts().await.unwrap();
    assert!(counts.contains(&(JobState::Running, 200)), "{counts:?}");
}

async fn an_expired_lease_is_requeued_and_its_stale_holder_fenced(backend: Backend) {
    let s = store(backend, "conf-lease").await;
    let id = new_id();
    s.insert(&[run_job(&id, "lease")], None, i64::MAX)
        .await
        .unwrap();
    let first = s.claim("lost-worker").await.unwrap().unwrap();
    assert_eq!(first.job.attempts, 1);
    // A heartbeat renews the lease: nothing is reaped while it keeps coming.
    for _ in 0..4 {
        tokio::time::sleep(Duration::from_millis(150)).await;
        assert_eq!(
            s.heartbeat(&id, &first.lease, 0.5).await.unwrap(),
            Some(false)
        );
        assert_eq!(s.reap_expired().await.unwrap().requeued, 0);
    }
    // Then the worker goes silent past its lease.
    tokio::time::sleep(Duration::from_millis(400)).await;
    let r = s.reap_expired().await.unwrap();
    assert_eq!((r.requeued, r.failed), (1, 0));
    assert_eq!(s.get(&id).await.unwrap().unwrap().state, JobState::Queued);
    let second = s.claim("new-worker").await.unwrap().unwrap();
    assert_eq!(second.job.attempts, 2);
    assert_ne!(second.lease, first.lease);
    // The stale holder can neither heartbeat, complete, fail nor release.
    assert_eq!(s.heartbeat(&id, &first.lease, 0.9).await.unwrap(), None);
    assert!(
        !s.complete(&id, &first.lease, completion(b"stale"))
            .await
            .unwrap()
    );
    assert!(
        !s.finish(&id, &first.lease, JobState::Failed, None)
            .await
            .unwrap()
    );
    assert!(!s.release(&id, &first.lease).await.unwrap());
    assert!(
        s.complete(&id, &second.lease, completion(b"fresh"))
            .await
            .unwrap()
    );
    let (bytes, _) = s.result(&id).await.unwrap().unwrap();
    assert_eq!(bytes, b"fresh", "exactly one result, the lease holder's");
    let job = s.get(&id).await.unwrap().unwrap();
    assert_eq!(job.state, JobState::Succeeded);
    assert!(job.finished_at.is_some());
}

async fn attempts_are_bounded_and_the_failure_lists_each(backend: Backend) {
    let s = store(backend, "conf-attempts").await;
    let id = new_id();
    s.insert(&[run_job(&id, "doomed")], None, i64::MAX)
        .await
        .unwrap();
    for attempt in 1..=2 {
        let c = s.claim(&format!("w{attempt}")).await.unwrap().unwrap();
        assert_eq!(c.job.attempts, attempt);
        tokio::time::sleep(Duration::from_millis(400)).await;
        let r = s.reap_expired().await.unwrap();
        let expected = if attempt < 2 { (1, 0) } else { (0, 1) };
        assert_eq!((r.requeued, r.failed), expected, "attempt {attempt}");
    }
    assert!(s.claim("w3").await.unwrap().is_none());
    let job = s.get(&id).await.unwrap().unwrap();
    assert_eq!(job.state, JobState::Failed);
    let err = job.error.unwrap();
    assert_eq!(err["type"], "tag:quadsim,2026:problem/attempts-exhausted");
    let errors = err["errors"].as_array().unwrap();
    assert_eq!(errors.len(), 2);
    assert_eq!(errors[0]["worker"], "w1");
    assert_eq!(errors[1]["worker"], "w2");
    assert!(
        errors[1]["reason"]
            .as_str()
            .unwrap()
            .contains("lease expired")
    );
}

async fn cancel_release_and_delete(backend: Backend) {
    let s = store(backend, "conf-cancel").await;
    // Ids are time-ordered: the one made first sorts first among jobs of the same ms.
    let running = new_id();
    let queued = new_id();
    s.insert(&[run_job(&running, "r")], None, i64::MAX)
        .await
        .unwrap();
    s.insert(&[run_job(&queued, "q")], None, i64::MAX)
        .await
        .unwrap();
    let c = s.claim("w").await.unwrap().unwrap();
    assert_eq!(c.job.id, running, "oldest first");
    assert_eq!(
        s.request_cancel(&[queued.clone(), running.clone()])
            .await
            .unwrap(),
        2
    );
    assert_eq!(
        s.get(&queued).await.unwrap().unwrap().state,
        JobState::Cancelled
    );
    assert_eq!(
        s.heartbeat(&running, &c.lease, 0.1).await.unwrap(),
        Some(true)
    );
    assert!(
        s.finish(&running, &c.lease, JobState::Cancelled, None)
            .await
            .unwrap()
    );
    assert_eq!(
        s.get(&running).await.unwrap().unwrap().state,
        JobState::Cancelled
    );

    // Release: back to the queue with the attempt given back.
    let r = new_id();
    s.insert(&[run_job(&r, "release")], None, i64::MAX)
        .await
        .unwrap();
    let c = s.claim("w").await.unwrap().unwrap();
    assert!(s.release(&r, &c.lease).await.unwrap());
    let j = s.get(&r).await.unwrap().unwrap();
    assert_eq!((j.state, j.attempts), (JobState::Queued, 0));
    let c = s.claim("w").await.unwrap().unwrap();
    assert!(s.complete(&r, &c.lease, completion(b"PAR1")).await.unwrap());
    assert!(s.result(&r).await.unwrap().is_some());
    assert!(s.delete(&r).await.unwrap());
    assert!(s.get(&r).await.unwrap().is_none());
    assert!(
        s.result(&r).await.unwrap().is_none(),
        "the result goes with its job"
    );
    assert!(!s.delete(&r).await.unwrap());
}

async fn idempotent_inserts_replay_refuse_and_race_to_one_job(backend: Backend) {
    let s = store(backend, "conf-idem").await;
    let idem = Idempotency {
        key: "k1".to_string(),
        fingerprint: "fp-a".to_string(),
    };
    let first = new_id();
    assert_eq!(
        s.insert(&[run_job(&first, "a")], Some(&idem), i64::MAX)
            .await
            .unwrap(),
        Inserted::Created(first.clone())
    );
    assert_eq!(
        s.insert(&[run_job(&new_id(), "a")], Some(&idem), i64::MAX)
            .await
            .unwrap(),
        Inserted::Replayed(first.clone())
    );
    let other = Idempotency {
        key: "k1".to_string(),
        fingerprint: "fp-b".to_string(),
    };
    assert_eq!(
        s.insert(&[run_job(&new_id(), "b")], Some(&other), i64::MAX)
            .await
            .unwrap(),
        Inserted::KeyReused
    );
    // Read before an insert (a batch asks first, to spare a replay its expansion): the
    // same answers, none for an unused key or another owner's.
    assert_eq!(
        s.find_key(&None, &idem).await.unwrap(),
        Some(Inserted::Replayed(first.clone()))
    );
    assert_eq!(
        s.find_key(&None, &other).await.unwrap(),
        Some(Inserted::KeyReused)
    );
    let unused = Idempotency {
        key: "unused".to_string(),
        fingerprint: "fp-a".to_string(),
    };
    assert_eq!(s.find_key(&None, &unused).await.unwrap(), None);
    assert_eq!(
        s.find_key(&Some("someone".to_string()), &idem)
            .await
            .unwrap(),
        None
    );
    // Eight racing requests with one new key: one job, seven replays, no error.
    let race = Idempotency {
        key: "k2".to_string(),
        fingerprint: "fp".to_string(),
    };
    let mut tasks = Vec::new();
    for _ in 0..8 {
        let (s, race) = (s.clone(), race.clone());
        tasks.push(tokio::spawn(async move {
            s.insert(&[run_job(&new_id(), "race")], Some(&race), i64::MAX)
                .await
                .unwrap()
        }));
    }
    let mut ids = HashSet::new();
    let mut created = 0;
    for t in tasks {
        match t.await.unwrap() {
            Inserted::Created(id) => {
                created += 1;
                ids.insert(id);
            }
            Inserted::Replayed(id) => {
                ids.insert(id);
            }
            other => panic!("same fingerprint, no limit: {other:?}"),
        }
    }
    assert_eq!((created, ids.len()), (1, 1));
}

async fn pages_are_stable_while_jobs_arrive(backend: Backend) {
    let s = store(backend, "conf-pages").await;
    let mut made = Vec::new();
    for i in 0..25 {
        let id = new_id();
        s.insert(&[run_job(&id, &format!("p{i}"))], None, i64::MAX)
            .await
            .unwrap();
        made.push(id);
        // Distinct creation times, so the order is by time, not only by id.
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    let mut seen = Vec::new();
    let mut before = None;
    loop {
        let page = s
            .list(&ListQuery {
                before: before.clone(),
                limit: 10,
                ..ListQuery::default()
            })
            .await
            .unwrap();
        // A job arriving mid-listing must not shift later pages.
        s.insert(&[run_job(&new_id(), "late")], None, i64::MAX)
            .await
            .unwrap();
        let Some(last) = page.last() else { break };
        before = Some((last.created_at, last.id.clone()));
        seen.extend(page.iter().map(|j| j.id.clone()));
    }
    made.reverse();
    assert_eq!(seen, made, "newest first, each once, none of the late ones");
}

async fn retention_purges_finished_jobs_only(backend: Backend) {
    let s = store(backend, "conf-purge").await;
    let (done, waiting) = (new_id(), new_id());
    s.insert(&[run_job(&done, "done")], None, i64::MAX)
        .await
        .unwrap();
    let c = s.claim("w").await.unwrap().unwrap();
    assert!(s.complete(&done, &c.lease, completion(b"x")).await.unwrap());
    s.insert(&[run_job(&waiting, "waiting")], None, i64::MAX)
        .await
        .unwrap();
    let future = quadsim::timefmt::now_ms() + 60_000;
    assert_eq!(s.purge_finished_before(future).await.unwrap(), 1);
    assert!(s.get(&done).await.unwrap().is_none());
    assert!(s.get(&waiting).await.unwrap().is_some());
}

async fn a_group_counts_its_unfinished_children(backend: Backend) {
    let s = store(backend, "conf-group").await;
    let (parent, kids) = batch_of(&s, 3).await;
    // Another group's and a lone job's states do not count.
    s.insert(&[run_job(&new_id(), "lone")], None, i64::MAX)
        .await
        .unwrap();
    assert_eq!(s.unfinished_children(&parent).await.unwrap(), 3);
    let c = s.claim("w").await.unwrap().unwrap();
    assert_eq!(c.job.id, kids[0]);
    assert_eq!(
        s.unfinished_children(&parent).await.unwrap(),
        3,
        "running counts"
    );
    assert!(
        s.complete(&kids[0], &c.lease, completion(b"PAR1"))
            .await
            .unwrap()
    );
    assert_eq!(s.unfinished_children(&parent).await.unwrap(), 2);
    let c = s.claim("w").await.unwrap().unwrap();
    assert!(
        s.finish(&kids[1], &c.lease, JobState::Failed, None)
            .await
            .unwrap()
    );
    assert_eq!(s.unfinished_children(&parent).await.unwrap(), 1);
    s.request_cancel(std::slice::from_ref(&kids[2]))
        .await
        .unwrap();
    assert_eq!(
        s.unfinished_children(&parent).await.unwrap(),
        0,
        "all ended"
    );
    assert_eq!(
        s.unfinished_children(&new_id()).await.unwrap(),
        0,
        "no such group"
    );
}

/// The queue depth follows every transition into and out of `queued` (claims, cancels,
/// releases, expired leases, deletes), and an insert that would pass the limit writes
/// nothing, also when eight submitters race for the last places.
async fn the_queue_depth_follows_every_transition_and_bounds_inserts(backend: Backend) {
    let s = store(backend, "conf-depth").await;
    let depth = || async { s.queue_depth().await.unwrap() };
    let ids: Vec<String> = (0..5).map(|_| new_id()).collect();
    for id in &ids {
        s.insert(&[run_job(id, "d")], None, 5).await.unwrap();
    }
    assert_eq!(depth().await, 5);
    assert_eq!(
        s.insert(&[run_job(&new_id(), "over")], None, 5)
            .await
            .unwrap(),
        Inserted::QueueFull { depth: 5 }
    );
    let a = s.claim("w").await.unwrap().unwrap();
    let b = s.claim("w").await.unwrap().unwrap();
    assert_eq!(depth().await, 3);
    s.request_cancel(std::slice::from_ref(&ids[4]))
        .await
        .unwrap();
    assert_eq!(depth().await, 2, "a cancelled queued job leaves the queue");
    assert!(s.release(&a.job.id, &a.lease).await.unwrap());
    assert_eq!(depth().await, 3, "a released job is queued again");
    tokio::time::sleep(Duration::from_millis(400)).await;
    assert_eq!(s.reap_expired().await.unwrap().requeued, 1);
    assert_eq!(depth().await, 4, "an expired lease puts its job back");
    let _ = b;
    // Eight submitters, one place left: exactly one gets it.
    let mut tasks = Vec::new();
    for _ in 0..8 {
        let s = s.clone();
        tasks.push(tokio::spawn(async move {
            s.insert(&[run_job(&new_id(), "race")], None, 5)
                .await
                .unwrap()
        }));
    }
    let mut created = 0;
    for t in tasks {
        if matches!(t.await.unwrap(), Inserted::Created(_)) {
            created += 1;
        }
    }
    assert_eq!((created, depth().await), (1, 5));
}

/// A batch's parent and `n` queued children, inserted as one submission; their ids.
async fn batch_of(s: &Store, n: usize) -> (String, Vec<String>) {
    let parent = new_id();
    let mut rows = vec![NewJob {
        kind: JobKind::Batch,
        ..run_job(&parent, "study")
    }];
    let kids: Vec<String> = (0..n).map(|_| new_id()).collect();
    for (i, k) in kids.iter().enumerate() {
        rows.push(NewJob {
            parent_id: Some(parent.clone()),
            position: i as i64,
            ..run_job(k, &format!("kid{i}"))
        });
    }
    s.insert(&rows, None, i64::MAX).await.unwrap();
    (parent, kids)
}

/// A chunk takes the oldest queued run and the next children of its parent under one
/// lease, in order; one heartbeat renews them all and reads each one's cancel; one
/// settling write ends each as asked, fenced by the lease; a lone run is never chunked
/// with another group's rows.
async fn a_chunk_claims_a_batchs_children_under_one_lease_and_settles_them_at_once(
    backend: Backend,
) {
    let s = store(backend, "conf-chunk").await;
    let (parent, kids) = batch_of(&s, 6).await;
    let lone = new_id();
    s.insert(&[run_job(&lone, "lone")], None, i64::MAX)
        .await
        .unwrap();
    let mut asked_with = None;
    let chunk = s
        .claim_chunk("w", |first| {
            asked_with = Some(first.id.clone());
            4
        })
        .await
        .unwrap()
        .unwrap();
    assert_eq!(asked_with.as_deref(), Some(kids[0].as_str()));
    let ids: Vec<&str> = chunk.jobs.iter().map(|j| j.id.as_str()).collect();
    assert_eq!(
        ids,
        kids[..4].iter().map(String::as_str).collect::<Vec<_>>()
    );
    assert!(
        chunk
            .jobs
            .iter()
            .all(|j| j.parent_id.as_deref() == Some(parent.as_str()))
    );
    assert!(
        chunk
            .jobs
            .iter()
            .all(|j| j.attempts == 1 && j.state == JobState::Running)
    );
    assert_eq!(
        s.queue_depth().await.unwrap(),
        3,
        "two children and the lone run"
    );

    // The heartbeat renews all four past the lease, and sees a cancel on one of them.
    s.request_cancel(std::slice::from_ref(&kids[2]))
        .await
        .unwrap();
    for _ in 0..3 {
        tokio::time::sleep(Duration::from_millis(150)).await;
        let held = s
            .heartbeat_chunk(&chunk.lease, &kids[1], 0.5)
            .await
            .unwrap();
        let mut held: Vec<(String, bool)> = held;
        held.sort();
        let mut want: Vec<(String, bool)> = kids[..4]
            .iter()
            .map(|k| (k.clone(), k == &kids[2]))
            .collect();
        want.sort();
        assert_eq!(held, want);
        assert_eq!(s.reap_expired().await.unwrap().requeued, 0);
    }
    assert_eq!(
        s.get(&kids[1]).await.unwrap().unwrap().progress.to_bits(),
        0.5f64.to_bits()
    );
    assert_eq!(
        s.get(&kids[0]).await.unwrap().unwrap().progress.to_bits(),
        0f64.to_bits()
    );

    // A stale lease writes nothing; the holder's one transaction writes every end (the
    // summary-only success by the one statement for a chunk's, beside the rest).
    let summary_only = json!({"outcome": "goal_reached", "metrics": {"steps": 1.0e-7}});
    let ends = |bytes: &'static [u8]| {
        vec![
            (
                kids[0].clone(),
                Settle::Succeeded(Completion {
                    outcome: "goal_reached".to_string(),
                    summary: summary_only.clone(),
                    result: None,
                }),
            ),
            (kids[1].clone(), Settle::Succeeded(completion(bytes))),
            (
                kids[2].clone(),
                Settle::Ended {
                    state: JobState::Cancelled,
                    error: None,
                },
            ),
            (kids[3].clone(), Settle::Released),
        ]
    };
    assert_eq!(
        s.settle("not-the-lease", ends(b"stale")).await.unwrap(),
        [false; 4]
    );
    assert_eq!(
        s.settle(&chunk.lease, ends(b"PAR1")).await.unwrap(),
        [true; 4]
    );
    assert_eq!(
        s.settle(&chunk.lease, ends(b"again")).await.unwrap(),
        [false; 4],
        "once"
    );
    let state = |i: usize| {
        let s = s.clone();
        let id = kids[i].clone();
        async move { s.get(&id).await.unwrap().unwrap() }
    };
    let bulk = state(0).await;
    assert_eq!(bulk.state, JobState::Succeeded);
    assert_eq!(bulk.outcome.as_deref(), Some("goal_reached"));
    assert_eq!(bulk.summary, Some(summary_only.clone()));
    assert!(bulk.finished_at.is_some() && bulk.progress.to_bits() == 1f64.to_bits());
    assert!(s.result(&kids[0]).await.unwrap().is_none());
    assert_eq!(state(1).await.state, JobState::Succeeded);
    assert_eq!(s.result(&kids[1]).await.unwrap().unwrap().0, b"PAR1");
    assert_eq!(state(2).await.state, JobState::Cancelled);
    let released = state(3).await;
    assert_eq!(
        (released.state, released.attempts),
        (JobState::Queued, 0),
        "no attempt spent"
    );

    // The next chunk of this parent takes what is left of it, never the lone run.
    let rest = s.claim_chunk("w", |_| 10).await.unwrap().unwrap();
    let ids: Vec<&str> = rest.jobs.iter().map(|j| j.id.as_str()).collect();
    assert_eq!(ids, [kids[3].as_str(), kids[4].as_str(), kids[5].as_str()]);
    let alone = s.claim_chunk("w", |_| 10).await.unwrap().unwrap();
    assert_eq!(alone.jobs.len(), 1, "a run without a parent comes alone");
    assert_eq!(alone.jobs[0].id, lone);
}

/// Eight claimers of chunks split a 300-child batch: every child claimed once.
async fn concurrent_chunk_claimers_take_each_child_exactly_once(backend: Backend) {
    let s = store(backend, "conf-chunks").await;
    let (_, kids) = batch_of(&s, 300).await;
    let mut tasks = Vec::new();
    for w in 0..8 {
        let s = s.clone();
        tasks.push(tokio::spawn(async move {
            let mut got = Vec::new();
            while let Some(c) = s.claim_chunk(&format!("w{w}"), |_| 7).await.unwrap() {
                assert!(c.jobs.len() <= 7);
                got.extend(c.jobs.into_iter().map(|j| j.id));
            }
            got
        }));
    }
    let mut all = Vec::new();
    for t in tasks {
        all.extend(t.await.unwrap());
    }
    let unique: HashSet<&String> = all.iter().collect();
    assert_eq!(
        (all.len(), unique.len()),
        (300, 300),
        "every child once, none twice"
    );
    assert!(kids.iter().all(|k| unique.contains(k)));
}

on_both_stores!(
    a_chunk_claims_a_batchs_children_under_one_lease_and_settles_them_at_once,
    concurrent_chunk_claimers_take_each_child_exactly_once,
    the_queue_depth_follows_every_transition_and_bounds_inserts,
    concurrent_claimers_take_each_job_exactly_once,
    an_expired_lease_is_requeued_and_its_stale_holder_fenced,
    attempts_are_bounded_and_the_failure_lists_each,
    cancel_release_and_delete,
    idempotent_inserts_replay_refuse_and_race_to_one_job,
    pages_are_stable_while_jobs_arrive,
    retention_purges_finished_jobs_only,
    a_group_counts_its_unfinished_children,
);
