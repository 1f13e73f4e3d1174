"""Figures (never compute physics), tables and HTML reports.

Flight figures per trial (thesis figures 4.13-4.24)::

    from bayesaero.report import flight_plot_data, plot_trial, write_flight_report
    data = flight_plot_data(trial, trial_solution)     # arrays: residuals, alpha_t, Mach, polar
    fig = plot_trial(data)                             # matplotlib Figure (Agg, no pyplot)
    write_flight_report(campaign, solutions, "reports/flight", title="Basic Finner")

The report of results folders (``bayesaero report``, :mod:`bayesaero.report.document`)::

    from bayesaero.report import write_report
    write_report(["reports/demo"], "reports/demo/report.html", pdf=True)   # page, CSV, PDF
"""

from .document import Report, build_report, folder_section, print_pdf, render_html, report_section, write_report
from .flight import (
    FlightPlotData,
    complex_yaw,
    draw_angle_and_mach,
    draw_magnetometer,
    draw_polar,
    draw_velocity,
    flight_plot_data,
    flight_summary,
    plot_trial,
    polar_coordinates,
    write_flight_report,
)

__all__ = [
    "Report",
    "build_report",
    "folder_section",
    "print_pdf",
    "render_html",
    "report_section",
    "write_report",
    "FlightPlotData",
    "complex_yaw",
    "draw_angle_and_mach",
    "draw_magnetometer",
    "draw_polar",
    "draw_velocity",
    "flight_plot_data",
    "flight_summary",
    "plot_trial",
    "polar_coordinates",
    "write_flight_report",
]
