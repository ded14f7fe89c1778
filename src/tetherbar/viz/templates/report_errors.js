"use strict";
window.tbErrors = [];
window.tbReportError = function (msg) {
  window.tbErrors.push(String(msg));
  document.body.dataset.render = "error";
  var box = document.getElementById("tb-errors");
  if (box) {
    box.textContent = "JavaScript error: " + window.tbErrors.join("\n");
    box.hidden = false;
  }
};
window.addEventListener("error", function (e) {
  window.tbReportError(e.message + " (line " + e.lineno + ":" + e.colno + ")");
});
document.addEventListener("securitypolicyviolation", function (e) {
  window.tbReportError("blocked by the page's offline policy: " + e.blockedURI);
});
window.addEventListener("unhandledrejection", function (e) {
  window.tbReportError("unhandled rejection: " + e.reason);
});
