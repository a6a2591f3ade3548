//! Who is speaking, repeated while they speak.
//!
//! A speech event says only that someone started or stopped speaking. A
//! service that starts (or restarts, after a crash) in the middle of a turn
//! has missed the start and would label nobody as the speaker until the next
//! change — seconds of conversation lost to calibration. So the context
//! publisher sends "still speaking" ([`SpeechEvent::STILL_SPEAKING`]) for
//! each current speaker at a fixed interval. The service applies a repeat
//! only if it does not know that person speaks (and the start of their turn
//! is not waiting in its alignment), so the labels of an uninterrupted run
//! are the same with or without repeats.

use gazecal_ipc_types::{Id, SpeechEvent};

/// The current speakers, from the speech events of the recording, and when
/// their starts are next due to be repeated.
#[derive(Debug, Clone)]
pub struct SpeakerRepeat {
    speakers: Vec<Id>,
    interval_ns: u64,
    last_ns: Option<u64>,
}

impl SpeakerRepeat {
    /// Repeats every `interval_ns` (`CLOCK_MONOTONIC`); 0 never repeats.
    pub fn new(interval_ns: u64) -> SpeakerRepeat {
        SpeakerRepeat {
            speakers: Vec::new(),
            interval_ns,
            last_ns: None,
        }
    }

    /// Follows a speech event of the recording (sent, or skipped because it
    /// was late: the state is the recording's either way); a repeat changes
    /// nothing.
    pub fn observe(&mut self, event: &SpeechEvent) {
        let known = self.speakers.iter().position(|id| *id == event.id);
        match (event.speaking, known) {
            (1, None) => self.speakers.push(event.id),
            (0, Some(i)) => {
                self.speakers.swap_remove(i);
            }
            _ => {}
        }
    }

    /// The people speaking now, in the order they started (less those who
    /// stopped).
    pub fn speakers(&self) -> &[Id] {
        &self.speakers
    }

    /// The repeats to send at `now_ns`, stamped with session time `t`:
    /// every current speaker's when a repeat is due (the first one at once),
    /// none otherwise. Marks the repeat as done.
    pub fn due(&mut self, now_ns: u64, t: f64) -> impl Iterator<Item = SpeechEvent> + '_ {
        let due = self.interval_ns > 0
            && !self.speakers.is_empty()
            && self
                .last_ns
                .is_none_or(|last| now_ns.saturating_sub(last) >= self.interval_ns);
        if due {
            self.last_ns = Some(now_ns);
        }
        let speakers = if due { &self.speakers[..] } else { &[] };
        speakers.iter().map(move |&id| SpeechEvent {
            t,
            id,
            speaking: SpeechEvent::STILL_SPEAKING,
            reserved: [0; 7],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn event(id: &str, speaking: bool) -> SpeechEvent {
        SpeechEvent {
            t: 0.0,
            id: Id::new(id).unwrap(),
            speaking: u8::from(speaking),
            reserved: [0; 7],
        }
    }

    fn names(events: impl Iterator<Item = SpeechEvent>) -> Vec<(String, f64)> {
        events.map(|e| (e.id.to_string(), e.t)).collect()
    }

    #[test]
    fn repeats_the_current_speakers_at_the_interval_and_no_one_after_they_stop() {
        let mut r = SpeakerRepeat::new(1000 * MS);
        assert!(names(r.due(0, 0.0)).is_empty(), "nobody speaks");
        r.observe(&event("anna", true));
        r.observe(&event("ben", true));
        r.observe(&event("anna", true)); // a repeat of the recording's own: no change
        assert_eq!(
            names(r.due(5 * MS, 1.5)),
            [("anna".to_owned(), 1.5), ("ben".to_owned(), 1.5)],
            "the first repeat at once"
        );
        assert!(names(r.due(900 * MS, 1.9)).is_empty(), "not yet due");
        r.observe(&event("anna", false));
        assert_eq!(names(r.due(1005 * MS, 2.5)), [("ben".to_owned(), 2.5)]);
        r.observe(&event("ben", false));
        r.observe(&event("carl", false)); // stopping who never started: no change
        let mut repeat = event("ben", true);
        repeat.speaking = SpeechEvent::STILL_SPEAKING;
        r.observe(&repeat); // a repeat of someone who stopped: no change
        assert!(names(r.due(5000 * MS, 9.0)).is_empty(), "nobody speaks any more");
    }

    #[test]
    fn an_interval_of_zero_never_repeats() {
        let mut r = SpeakerRepeat::new(0);
        r.observe(&event("anna", true));
        assert_eq!(r.speakers().len(), 1);
        assert!(names(r.due(10_000 * MS, 3.0)).is_empty());
    }

    #[test]
    fn repeats_are_valid_speech_starts() {
        let mut r = SpeakerRepeat::new(MS);
        r.observe(&event("anna", true));
        let repeats: Vec<SpeechEvent> = r.due(0, 2.0).collect();
        assert_eq!(repeats.len(), 1);
        repeats[0].validate().unwrap();
        assert_eq!(repeats[0].speaking, SpeechEvent::STILL_SPEAKING);
    }
}
