"""The browser console: a thin viser layer over the control loop's snapshot."""
