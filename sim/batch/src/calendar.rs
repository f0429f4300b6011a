//! The exhibition calendar: which days the site is open and for how long.
//!
//! Pure date arithmetic (chrono's `NaiveDate`, no time zone, no clock). Venice 2015 is the default:
//! 5 May – 22 November, closed on Mondays, open 10:00–18:00.

use chrono::{Datelike, NaiveDate, NaiveDateTime, NaiveTime, TimeDelta, Weekday};

/// Why a calendar cannot be built as asked.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalendarError {
    /// The first day is after the last one.
    #[error("the exhibition starts on {first} but ends on {last}")]
    Reversed {
        /// First day asked for.
        first: NaiveDate,
        /// Last day of the exhibition.
        last: NaiveDate,
    },
    /// Opening hours outside (0, 24].
    #[error("opening hours must be between 0 and 24 per day, got {0}")]
    Hours(f64),
    /// The closing time would fall on the next day.
    #[error("opening at {open} for {hours} h would close after midnight")]
    PastMidnight {
        /// Opening time.
        open: NaiveTime,
        /// Hours open.
        hours: f64,
    },
}

/// The site's opening days and hours.
#[derive(Debug, Clone, PartialEq)]
pub struct Calendar {
    /// First day of the exhibition (inclusive).
    pub first: NaiveDate,
    /// Last day of the exhibition (inclusive).
    pub last: NaiveDate,
    /// Weekdays the site is closed.
    pub closed: Vec<Weekday>,
    /// Opening time (site local time).
    pub open: NaiveTime,
    /// Seconds open per day (whole seconds).
    pub seconds_open: u64,
}

/// First day of the Venice Biennale 2015 as the trees lived it.
pub const VENICE_FIRST: (i32, u32, u32) = (2015, 5, 5);
/// Last day of the Venice Biennale 2015.
pub const VENICE_LAST: (i32, u32, u32) = (2015, 11, 22);
/// Opening hour of the Giardini.
pub const VENICE_OPEN_HOUR: u32 = 10;
/// Hours open per day.
pub const VENICE_HOURS: f64 = 8.0;

/// One day the site is open.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OpeningDay {
    /// 0 for the first opening day simulated, then 1, 2, ...
    pub index: usize,
    /// The date.
    pub date: NaiveDate,
    /// When the site opens that day.
    pub opens: NaiveDateTime,
}

impl OpeningDay {
    /// The wall-clock time `seconds` (simulated) after opening.
    pub fn at(&self, seconds: f64) -> NaiveDateTime {
        let micros = (seconds * 1e6).round() as i64;
        self.opens + TimeDelta::microseconds(micros)
    }
}

impl Calendar {
    /// The Venice 2015 calendar: 5 May – 22 November, six days a week (closed Mondays), 10:00–18:00.
    pub fn venice_2015() -> Calendar {
        let date = |(y, m, d): (i32, u32, u32)| {
            NaiveDate::from_ymd_opt(y, m, d)
                .unwrap_or_else(|| unreachable!("constant dates are valid"))
        };
        Calendar {
            first: date(VENICE_FIRST),
            last: date(VENICE_LAST),
            closed: vec![Weekday::Mon],
            open: NaiveTime::from_hms_opt(VENICE_OPEN_HOUR, 0, 0)
                .unwrap_or_else(|| unreachable!("10:00 is a valid time")),
            seconds_open: (VENICE_HOURS * 3600.0) as u64,
        }
    }

    /// The same calendar starting on `first` instead (the `--from` override).
    pub fn starting(mut self, first: NaiveDate) -> Result<Calendar, CalendarError> {
        if first > self.last {
            return Err(CalendarError::Reversed {
                first,
                last: self.last,
            });
        }
        self.first = first;
        Ok(self)
    }

    /// The same calendar open `hours` a day (the `--hours` override).
    pub fn with_hours(mut self, hours: f64) -> Result<Calendar, CalendarError> {
        if !(hours.is_finite() && hours > 0.0 && hours <= 24.0) {
            return Err(CalendarError::Hours(hours));
        }
        let seconds = (hours * 3600.0).round() as u64;
        let closes = self.open.num_seconds_from_midnight_u64() + seconds;
        if closes > 86_400 {
            return Err(CalendarError::PastMidnight {
                open: self.open,
                hours,
            });
        }
        self.seconds_open = seconds;
        Ok(self)
    }

    /// Whether the site is open on `date`.
    pub fn is_open(&self, date: NaiveDate) -> bool {
        date >= self.first && date <= self.last && !self.closed.contains(&date.weekday())
    }

    /// The opening days from the first to the last, at most `limit` of them (all when `None`).
    pub fn days(&self, limit: Option<usize>) -> Vec<OpeningDay> {
        self.first
            .iter_days()
            .take_while(|d| *d <= self.last)
            .filter(|d| self.is_open(*d))
            .take(limit.unwrap_or(usize::MAX))
            .enumerate()
            .map(|(index, date)| OpeningDay {
                index,
                date,
                opens: date.and_time(self.open),
            })
            .collect()
    }
}

trait SecondsFromMidnight {
    fn num_seconds_from_midnight_u64(&self) -> u64;
}

impl SecondsFromMidnight for NaiveTime {
    fn num_seconds_from_midnight_u64(&self) -> u64 {
        use chrono::Timelike;
        u64::from(self.num_seconds_from_midnight())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn date(y: i32, m: u32, d: u32) -> NaiveDate {
        NaiveDate::from_ymd_opt(y, m, d).expect("test date")
    }

    #[test]
    fn venice_2015_has_about_172_days_of_eight_hours() {
        let c = Calendar::venice_2015();
        let days = c.days(None);
        // 202 calendar days, 28 of them Mondays (the "about 172").
        assert_eq!(days.len(), 174);
        assert_eq!(days[0].date, date(2015, 5, 5));
        assert_eq!(days[0].date.weekday(), Weekday::Tue);
        assert_eq!(days.last().map(|d| d.date), Some(date(2015, 11, 22)));
        assert!(days.iter().all(|d| d.date.weekday() != Weekday::Mon));
        assert_eq!(c.seconds_open, 28_800);
        assert_eq!(days[1].index, 1);
        assert_eq!(days[0].at(3_600.5).to_string(), "2015-05-05 11:00:00.500");
    }

    #[test]
    fn from_and_limit() {
        let c = Calendar::venice_2015()
            .starting(date(2015, 7, 4))
            .expect("inside");
        let days = c.days(Some(3));
        let dates: Vec<NaiveDate> = days.iter().map(|d| d.date).collect();
        // 4 July 2015 is a Saturday; Monday the 6th is closed.
        assert_eq!(
            dates,
            vec![date(2015, 7, 4), date(2015, 7, 5), date(2015, 7, 7)]
        );
        assert!(Calendar::venice_2015().starting(date(2016, 1, 1)).is_err());
    }

    #[test]
    fn hours_are_checked() {
        let c = Calendar::venice_2015();
        assert_eq!(c.clone().with_hours(0.5).map(|c| c.seconds_open), Ok(1_800));
        assert!(c.clone().with_hours(0.0).is_err());
        assert!(c.clone().with_hours(f64::NAN).is_err());
        assert!(matches!(
            c.with_hours(15.0),
            Err(CalendarError::PastMidnight { .. })
        ));
    }
}
