//! Named background jobs: every piece of work that would block the UI thread (opening a dataset,
//! copy from the previous frame, Save as…, importing and exporting annotations, reading and
//! saving `splits.json`, reading a file changed on disk to resolve a conflict, a file dialog,
//! building a map, a training) runs as a [`Job`] on a thread of its own, with a name, progress, a
//! cancel flag and a result, and is reported when its thread dies without one. The workbench
//! holds its jobs in one registry, [`Tasks`], each under the key of what it is for and with what
//! its result becomes (an action); the UI takes the actions of the jobs that ended once per
//! frame. Every job also lists itself, on spawn, in the list that [`Repaint`] carries, and leaves
//! it when it is dropped; the long-lived worker threads (frame loader, overlay and review-map
//! renderers) list each request they work on the same way ([`Repaint::busy`]). The status bar
//! shows that list, so no list of jobs is kept by hand.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{self, Receiver, Sender, TryRecvError};
use std::sync::{Arc, Mutex, Weak};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The UI's handle for background work: threads wake the UI with it (also before the context
/// exists: tests build the app first), and it holds the registry of the named jobs spawned with
/// it, which the status bar lists.
#[derive(Clone, Default)]
pub struct Repaint {
    ctx: Arc<Mutex<Option<egui::Context>>>,
    jobs: Arc<Mutex<Vec<Weak<Listed>>>>,
}

/// A job as the registry knows it: alive while its [`Job`] (or [`Busy`]) is.
struct Listed {
    name: String,
    progress: Arc<JobProgress>,
    started: Instant,
    /// Listed only once it has run this long (a worker's request, most of which take
    /// milliseconds: an entry that flickers in the status bar is noise).
    shown_after: Duration,
}

/// How long a long-lived worker's request runs before the status bar lists it.
pub const WORKER_SHOWN_AFTER: Duration = Duration::from_millis(250);

/// A request a long-lived worker thread (the frame loader, the overlay and review-map
/// renderers) has in hand: listed in the registry, as jobs are, while it is held, once it has
/// taken longer than [`WORKER_SHOWN_AFTER`].
pub struct Busy {
    _listed: Arc<Listed>,
}

impl Listed {
    fn summary(&self) -> JobSummary {
        JobSummary {
            name: self.name.clone(),
            fraction: self.progress.fraction(),
            seconds: self.started.elapsed().as_secs_f64(),
        }
    }
}

impl Repaint {
    pub fn request(&self) {
        if let Ok(guard) = self.ctx.lock()
            && let Some(ctx) = guard.as_ref()
        {
            ctx.request_repaint();
        }
    }

    /// Every job spawned with this handle that is still held, and every worker's request held
    /// longer than a moment, oldest first.
    pub fn running(&self) -> Vec<JobSummary> {
        let Ok(mut jobs) = self.jobs.lock() else {
            return Vec::new();
        };
        jobs.retain(|job| job.strong_count() > 0);
        jobs.iter()
            .filter_map(Weak::upgrade)
            .filter(|job| job.started.elapsed() >= job.shown_after)
            .map(|job| job.summary())
            .collect()
    }

    /// Lists `name` while the returned guard is held: a long-lived worker thread holds one while
    /// it works on a request. The UI is asked to repaint once the entry is due to show.
    pub fn busy(&self, name: &str) -> Busy {
        self.busy_after(name, WORKER_SHOWN_AFTER)
    }

    fn busy_after(&self, name: &str, shown_after: Duration) -> Busy {
        let listed = Arc::new(Listed {
            name: name.to_owned(),
            progress: Arc::default(),
            started: Instant::now(),
            shown_after,
        });
        self.register(&listed);
        if let Ok(guard) = self.ctx.lock()
            && let Some(ctx) = guard.as_ref()
        {
            ctx.request_repaint_after(shown_after);
        }
        Busy { _listed: listed }
    }

    fn register(&self, job: &Arc<Listed>) {
        if let Ok(mut jobs) = self.jobs.lock() {
            jobs.retain(|job| job.strong_count() > 0);
            jobs.push(Arc::downgrade(job));
        }
    }

    pub(super) fn set(&self, ctx: &egui::Context) {
        if let Ok(mut guard) = self.ctx.lock()
            && guard.is_none()
        {
            *guard = Some(ctx.clone());
        }
    }
}

/// Progress and cancellation shared between a job's thread and the UI.
#[derive(Debug, Default)]
pub struct JobProgress {
    done: AtomicUsize,
    total: AtomicUsize,
    cancel: AtomicBool,
}

impl JobProgress {
    /// Reports `done` of `total` steps.
    pub fn set(&self, done: usize, total: usize) {
        self.done.store(done, Ordering::Relaxed);
        self.total.store(total, Ordering::Relaxed);
    }

    /// The fraction done, when the job knows its total.
    pub fn fraction(&self) -> Option<f32> {
        let total = self.total.load(Ordering::Relaxed);
        (total > 0).then(|| self.done.load(Ordering::Relaxed) as f32 / total as f32)
    }

    /// Steps done and the total (0 when unknown).
    pub fn done_total(&self) -> (usize, usize) {
        (
            self.done.load(Ordering::Relaxed),
            self.total.load(Ordering::Relaxed),
        )
    }

    /// The flag behind [`Self::is_cancelled`], for library functions that take one.
    pub fn cancel_flag(&self) -> &AtomicBool {
        &self.cancel
    }

    /// Asks the job to stop at its next check.
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// Whether the user asked the job to stop; long jobs check it between steps.
    pub fn is_cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}

/// What polling a job found.
#[derive(Debug, PartialEq)]
pub enum Poll<T> {
    Running,
    Done(T),
    /// The thread ended without a result (it panicked); the text says how.
    Died(String),
}

/// One background job and its result of type `T`.
pub struct Job<T> {
    listed: Arc<Listed>,
    result: Receiver<T>,
    thread: Option<JoinHandle<()>>,
}

/// A running job as the status bar lists it.
#[derive(Clone, Debug, PartialEq)]
pub struct JobSummary {
    pub name: String,
    pub fraction: Option<f32>,
    pub seconds: f64,
}

impl<T: Send + 'static> Job<T> {
    /// Starts `work` on a thread named after the job, listed in `repaint`'s registry while the
    /// job is held; the UI is asked to repaint when it ends. The error is the message for the
    /// user when no thread could be started.
    pub fn spawn(
        name: &str,
        repaint: &Repaint,
        work: impl FnOnce(&JobProgress) -> T + Send + 'static,
    ) -> Result<Self, String> {
        let progress = Arc::new(JobProgress::default());
        let (tx, rx) = mpsc::channel();
        let thread_progress = Arc::clone(&progress);
        let waker = repaint.clone();
        let thread = std::thread::Builder::new()
            .name(format!(
                "stemmark-{}",
                name.to_lowercase().replace(' ', "-")
            ))
            .spawn(move || {
                let result = work(&thread_progress);
                let _ = tx.send(result);
                waker.request();
            })
            .map_err(|e| format!("cannot start {name}: {e}"))?;
        let listed = Arc::new(Listed {
            name: name.to_owned(),
            progress,
            started: Instant::now(),
            shown_after: Duration::ZERO,
        });
        repaint.register(&listed);
        Ok(Self {
            listed,
            result: rx,
            thread: Some(thread),
        })
    }
}

impl<T> Job<T> {
    pub fn name(&self) -> &str {
        &self.listed.name
    }

    /// Once the job ended: its result, or the message of how its thread died.
    pub fn finished(&mut self) -> Option<Result<T, String>> {
        match self.poll() {
            Poll::Running => None,
            Poll::Done(result) => Some(Ok(result)),
            Poll::Died(message) => Some(Err(message)),
        }
    }

    /// Blocks until the job ends: its result, or how its thread died (for the close of the
    /// window, which must not leave work half done).
    pub fn wait(mut self) -> Result<T, String> {
        match self.result.recv() {
            Ok(result) => {
                if let Some(thread) = self.thread.take() {
                    let _ = thread.join();
                }
                Ok(result)
            }
            Err(_) => match self.poll() {
                Poll::Done(result) => Ok(result),
                Poll::Died(message) => Err(message),
                Poll::Running => Err(format!("{} ended without a result", self.name())),
            },
        }
    }

    /// The result once the job is done, or how its thread died.
    pub fn poll(&mut self) -> Poll<T> {
        match self.result.try_recv() {
            Ok(result) => {
                if let Some(thread) = self.thread.take() {
                    let _ = thread.join();
                }
                Poll::Done(result)
            }
            Err(TryRecvError::Empty) => Poll::Running,
            Err(TryRecvError::Disconnected) => {
                let how = match self.thread.take().map(JoinHandle::join) {
                    Some(Err(payload)) => panic_text(payload.as_ref()),
                    _ => "it ended without a result".to_owned(),
                };
                Poll::Died(format!("{} stopped unexpectedly: {how}", self.name()))
            }
        }
    }
}

/// A long-lived thread that serves requests (the overlay and the model workers): dropping it
/// closes the request channel, which ends the thread's loop after the request in hand, and
/// waits for the thread.
pub struct ServingThread<R> {
    requests: Option<Sender<R>>,
    thread: Option<JoinHandle<()>>,
}

impl<R: Send + 'static> ServingThread<R> {
    /// Starts `serve` on a named thread with the receiving end of the request channel.
    pub fn spawn(
        name: &str,
        serve: impl FnOnce(Receiver<R>) + Send + 'static,
    ) -> std::io::Result<Self> {
        let (requests, request_rx) = mpsc::channel::<R>();
        let thread = std::thread::Builder::new()
            .name(name.to_owned())
            .spawn(move || serve(request_rx))?;
        Ok(Self {
            requests: Some(requests),
            thread: Some(thread),
        })
    }

    /// Sends a request; `false` when the thread has ended.
    pub fn send(&self, request: R) -> bool {
        self.requests
            .as_ref()
            .is_some_and(|r| r.send(request).is_ok())
    }
}

impl<R> Drop for ServingThread<R> {
    fn drop(&mut self) {
        self.requests = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// Every background job of the workbench, each under the key of what it is for, and what each
/// becomes when it ends: the UI polls the registry once per frame and applies the actions the
/// finished jobs turned into, as it applies the panels' actions. So no job needs a field and a
/// poll function of its own, and none can be forgotten unpolled. The registry holds at most one
/// job per key: a newer one replaces the older, whose result is then dropped (its thread runs to
/// its end unheard). `A` is the action type, `K` the key type.
pub struct Tasks<K, A> {
    repaint: Repaint,
    pending: Vec<(K, Box<dyn Pending<A>>)>,
    serial: u64,
}

/// A job and what its result becomes.
trait Pending<A> {
    fn listed(&self) -> &Listed;
    /// The action, once the job ended (`None` while it runs).
    fn poll(&mut self) -> Option<A>;
    /// Blocks until the job ends: the action.
    fn wait(self: Box<Self>) -> A;
}

struct Finishing<T, F> {
    job: Job<T>,
    finish: Option<F>,
}

impl<T, A, F: FnOnce(Result<T, String>) -> A> Pending<A> for Finishing<T, F> {
    fn listed(&self) -> &Listed {
        &self.job.listed
    }

    fn poll(&mut self) -> Option<A> {
        let outcome = self.job.finished()?;
        self.finish.take().map(|finish| finish(outcome))
    }

    fn wait(self: Box<Self>) -> A {
        let Self { job, finish } = *self;
        let outcome = job.wait();
        // `finish` is taken only by `poll`, which removes the job from the registry.
        let finish = finish.unwrap_or_else(|| unreachable!("a job is finished once"));
        finish(outcome)
    }
}

impl<K: Copy + PartialEq, A> Tasks<K, A> {
    /// An empty registry whose jobs wake the UI through `repaint` and are listed in its
    /// registry.
    pub fn new(repaint: Repaint) -> Self {
        Self {
            repaint,
            pending: Vec::new(),
            serial: 0,
        }
    }

    /// Starts `work` as the job `key`, named `name` in the status bar; its result (or how its
    /// thread died) becomes `finish`'s action once it ends. A job of the same key is replaced.
    /// The error is the message for the user when no thread could be started.
    pub fn spawn<T: Send + 'static>(
        &mut self,
        key: K,
        name: &str,
        work: impl FnOnce(&JobProgress) -> T + Send + 'static,
        finish: impl FnOnce(Result<T, String>) -> A + 'static,
    ) -> Result<(), String>
    where
        A: 'static,
    {
        let job = Job::spawn(name, &self.repaint, work)?;
        self.forget(|k| *k == key);
        let finishing = Finishing {
            job,
            finish: Some(finish),
        };
        self.pending.push((key, Box::new(finishing)));
        Ok(())
    }

    /// A number not given before, for keys of jobs that run side by side.
    pub fn serial(&mut self) -> u64 {
        self.serial += 1;
        self.serial
    }

    /// Whether the job `key` runs.
    pub fn is_running(&self, key: K) -> bool {
        self.pending.iter().any(|(k, _)| *k == key)
    }

    /// Whether any job whose key `matches` runs.
    pub fn any_running(&self, matches: impl Fn(&K) -> bool) -> bool {
        self.pending.iter().any(|(k, _)| matches(k))
    }

    /// The progress of the job `key`, while it runs.
    pub fn progress(&self, key: K) -> Option<&JobProgress> {
        self.find(key).map(|listed| &*listed.progress)
    }

    /// How long the job `key` has run.
    pub fn elapsed_secs(&self, key: K) -> Option<f64> {
        self.find(key)
            .map(|listed| listed.started.elapsed().as_secs_f64())
    }

    /// Asks the job `key` to stop at its next check; its result still comes in.
    pub fn cancel(&self, key: K) {
        if let Some(listed) = self.find(key) {
            listed.progress.cancel();
        }
    }

    /// Drops the jobs whose key `matches`, asking them to stop: their results will not be
    /// applied.
    pub fn forget(&mut self, matches: impl Fn(&K) -> bool) {
        self.pending.retain(|(k, pending)| {
            let forgotten = matches(k);
            if forgotten {
                pending.listed().progress.cancel();
            }
            !forgotten
        });
    }

    /// The action of a job that ended, the oldest first; `None` when none has. The UI applies
    /// each before it asks for the next, so what one does (forgetting the jobs of a dataset
    /// that another replaced) holds for the next.
    pub fn next_finished(&mut self) -> Option<A> {
        let (i, action) = self
            .pending
            .iter_mut()
            .enumerate()
            .find_map(|(i, (_, pending))| pending.poll().map(|action| (i, action)))?;
        self.pending.remove(i);
        Some(action)
    }

    /// Waits for every job whose key `matches` (the close of the window, which must not leave
    /// work half done): their actions.
    pub fn wait(&mut self, matches: impl Fn(&K) -> bool) -> Vec<A> {
        let (waited, kept): (Vec<_>, Vec<_>) = std::mem::take(&mut self.pending)
            .into_iter()
            .partition(|(k, _)| matches(k));
        self.pending = kept;
        waited
            .into_iter()
            .map(|(_, pending)| pending.wait())
            .collect()
    }

    /// Asks the job `key` to stop and waits for it to end, at most `timeout`; its result is
    /// dropped (the close of the window: a training stops at its next step, with a checkpoint,
    /// so that none goes on after stemmark has closed).
    pub fn stop_and_wait(&mut self, key: K, timeout: Duration) {
        self.cancel(key);
        let started = Instant::now();
        while let Some(i) = self.pending.iter().position(|(k, _)| *k == key) {
            let ended = self
                .pending
                .get_mut(i)
                .is_none_or(|(_, pending)| pending.poll().is_some());
            if ended {
                self.pending.remove(i);
                return;
            }
            if started.elapsed() >= timeout {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn find(&self, key: K) -> Option<&Listed> {
        self.pending
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, pending)| pending.listed())
    }
}

impl<K, A> Drop for Tasks<K, A> {
    /// The workbench is going away: every job still running is asked to stop (a split export
    /// resumes when it is run again; the jobs that must end are waited for before, in
    /// [`Tasks::wait`]).
    fn drop(&mut self) {
        for (_, pending) in &self.pending {
            pending.listed().progress.cancel();
        }
    }
}

/// The message a panic carried.
fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "it panicked".to_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A registry of tests: keys are numbers, actions texts.
    type TestTasks = Tasks<u8, String>;

    /// The next action of `tasks`, once a job ends (within 2.5 s).
    fn next(tasks: &mut TestTasks) -> Option<String> {
        for _ in 0..500 {
            if let Some(action) = tasks.next_finished() {
                return Some(action);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        None
    }

    fn text<T: std::fmt::Debug>(outcome: Result<T, String>) -> String {
        match outcome {
            Ok(value) => format!("{value:?}"),
            Err(e) => format!("died: {e}"),
        }
    }

    #[test]
    fn a_job_finishes_into_its_action_and_leaves_the_registry() {
        let mut tasks = TestTasks::new(Repaint::default());
        let (go, wait_for_go) = mpsc::channel::<()>();
        tasks
            .spawn(
                1,
                "Count",
                move |p| {
                    p.set(3, 4);
                    let _ = wait_for_go.recv();
                    42
                },
                |outcome| format!("counted {}", text(outcome)),
            )
            .unwrap();
        assert!(tasks.is_running(1));
        assert!(!tasks.is_running(2));
        assert_eq!(tasks.next_finished(), None, "it waits for go");
        for _ in 0..500 {
            if tasks.progress(1).and_then(JobProgress::fraction).is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(
            tasks.progress(1).and_then(JobProgress::fraction),
            Some(0.75)
        );
        go.send(()).unwrap();
        assert_eq!(next(&mut tasks).as_deref(), Some("counted 42"));
        assert!(!tasks.is_running(1));
        assert!(tasks.progress(1).is_none());
    }

    #[test]
    fn a_newer_job_of_a_key_replaces_the_older_whose_result_is_dropped() {
        let mut tasks = TestTasks::new(Repaint::default());
        let (release, held) = mpsc::channel::<()>();
        tasks
            .spawn(
                7,
                "Plan",
                move |p| {
                    let _ = held.recv();
                    p.is_cancelled()
                },
                |outcome| format!("old {}", text(outcome)),
            )
            .unwrap();
        tasks
            .spawn(
                7,
                "Plan",
                |_| "new settings",
                |o| format!("new {}", text(o)),
            )
            .unwrap();
        drop(release);
        assert_eq!(next(&mut tasks).as_deref(), Some("new \"new settings\""));
        // The older job is no longer held: its result has nowhere to come.
        assert!(!tasks.is_running(7));
        assert_eq!(tasks.next_finished(), None);
    }

    #[test]
    fn forgotten_jobs_are_asked_to_stop_and_never_applied() {
        let mut tasks = TestTasks::new(Repaint::default());
        let (stopped, seen) = mpsc::channel();
        tasks
            .spawn(
                1,
                "Read",
                move |p| {
                    while !p.is_cancelled() {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                    let _ = stopped.send(());
                },
                |_| "applied".to_owned(),
            )
            .unwrap();
        tasks
            .spawn(2, "Keep", |_| 2, |o| format!("kept {}", text(o)))
            .unwrap();
        tasks.forget(|key| *key == 1);
        assert!(
            seen.recv_timeout(Duration::from_secs(5)).is_ok(),
            "the thread stops"
        );
        assert_eq!(next(&mut tasks).as_deref(), Some("kept 2"));
        assert_eq!(tasks.next_finished(), None);
    }

    #[test]
    fn finished_jobs_come_oldest_first_one_at_a_time() {
        let mut tasks = TestTasks::new(Repaint::default());
        for key in [3, 1, 2] {
            tasks.spawn(key, "Job", move |_| key, text).unwrap();
        }
        std::thread::sleep(Duration::from_millis(50));
        let order: Vec<_> = (0..3).filter_map(|_| next(&mut tasks)).collect();
        assert_eq!(order, ["3", "1", "2"]);
    }

    #[test]
    fn the_registry_lists_every_job_while_it_is_held() {
        let repaint = Repaint::default();
        let mut tasks = TestTasks::new(repaint.clone());
        let (release, held) = mpsc::channel::<()>();
        tasks.spawn(1, "First", |_| 1, text).unwrap();
        tasks
            .spawn(
                2,
                "Second",
                move |p| {
                    p.set(1, 2);
                    let _ = held.recv();
                },
                text,
            )
            .unwrap();
        let names = |r: &Repaint| r.running().into_iter().map(|j| j.name).collect::<Vec<_>>();
        assert_eq!(names(&repaint), ["First", "Second"]);
        // A finished job's action taken, the job leaves the list.
        assert_eq!(next(&mut tasks).as_deref(), Some("1"));
        assert_eq!(names(&repaint), ["Second"]);
        drop(release);
        drop(tasks);
        assert!(repaint.running().is_empty());
    }

    #[test]
    fn a_worker_s_request_is_listed_while_held_once_it_takes_longer_than_a_moment() {
        let repaint = Repaint::default();
        let names = |r: &Repaint| r.running().into_iter().map(|j| j.name).collect::<Vec<_>>();
        // A request that has not run its moment yet is held but not listed.
        let quick = repaint.busy_after("Rendering the overlay", Duration::from_secs(3600));
        assert!(repaint.running().is_empty());
        let slow = repaint.busy_after("Reading frame A-W4/000001", Duration::ZERO);
        assert_eq!(names(&repaint), ["Reading frame A-W4/000001"]);
        let job = Job::spawn("Export", &repaint, |_| ()).unwrap();
        assert_eq!(names(&repaint), ["Reading frame A-W4/000001", "Export"]);
        drop(slow);
        assert_eq!(names(&repaint), ["Export"]);
        drop((quick, job));
        assert!(repaint.running().is_empty());
    }

    #[test]
    fn a_dead_thread_finishes_into_its_action_with_the_panic() {
        let mut tasks = TestTasks::new(Repaint::default());
        tasks
            .spawn(1, "Crash", |_| -> u8 { panic!("disk on fire") }, text)
            .unwrap();
        let action = next(&mut tasks).unwrap();
        assert!(
            action.starts_with("died: Crash stopped unexpectedly"),
            "{action}"
        );
        assert!(action.contains("disk on fire"), "{action}");
    }

    #[test]
    fn cancel_reaches_the_thread_and_its_result_still_comes_in() {
        let mut tasks = TestTasks::new(Repaint::default());
        let wait = |p: &JobProgress| {
            while !p.is_cancelled() {
                std::thread::sleep(Duration::from_millis(1));
            }
            "stopped"
        };
        tasks.spawn(1, "Wait", wait, text).unwrap();
        tasks.cancel(1);
        assert_eq!(next(&mut tasks).as_deref(), Some("\"stopped\""));
    }

    #[test]
    fn waiting_ends_the_jobs_it_names_and_keeps_the_others() {
        let mut tasks = TestTasks::new(Repaint::default());
        let slow = |_: &JobProgress| {
            std::thread::sleep(Duration::from_millis(30));
            "closed"
        };
        tasks.spawn(1, "Closing A", slow, text).unwrap();
        tasks.spawn(2, "Closing B", slow, text).unwrap();
        let (release, held) = mpsc::channel::<()>();
        tasks
            .spawn(9, "Other", move |_| held.recv().is_ok(), text)
            .unwrap();
        let waited = tasks.wait(|key| *key < 9);
        assert_eq!(waited, ["\"closed\"", "\"closed\""]);
        assert!(tasks.is_running(9));
        drop(release);
    }

    #[test]
    fn stop_and_wait_asks_the_job_to_stop_and_waits_for_it_at_most_the_timeout() {
        let mut tasks = TestTasks::new(Repaint::default());
        let until_cancelled = |p: &JobProgress| {
            while !p.is_cancelled() {
                std::thread::sleep(Duration::from_millis(1));
            }
        };
        tasks.spawn(1, "Training", until_cancelled, text).unwrap();
        tasks.stop_and_wait(1, Duration::from_secs(10));
        assert!(!tasks.is_running(1), "it stopped within the timeout");
        let (_release, held) = mpsc::channel::<()>();
        tasks
            .spawn(2, "Stubborn", move |_| held.recv().is_ok(), text)
            .unwrap();
        let started = Instant::now();
        tasks.stop_and_wait(2, Duration::from_millis(50));
        assert!(started.elapsed() < Duration::from_secs(5));
        assert!(
            tasks.is_running(2),
            "a job that does not stop is left after the timeout"
        );
    }
}
