// Draws every figure the server embedded as <script type="application/json" data-figure="ID">.
// No data is fetched: the page holds it all, so a shared URL shows exactly what it showed.
(function () {
  "use strict";
  var config = { responsive: true, displaylogo: false, modeBarButtonsToRemove: ["select2d", "lasso2d"] };
  document.querySelectorAll('script[type="application/json"][data-figure]').forEach(function (node) {
    var target = document.getElementById(node.getAttribute("data-figure"));
    if (!target) { return; }
    var figure = JSON.parse(node.textContent);
    Plotly.newPlot(target, figure.data, figure.layout, config);
  });
  // Empty selects and times are left out of the query, so shared URLs stay short.
  document.querySelectorAll("form.filters").forEach(function (form) {
    form.addEventListener("submit", function () {
      form.querySelectorAll("input, select").forEach(function (field) {
        if (!field.value) { field.disabled = true; }
      });
    });
  });
  // A command to copy: the clipboard where the browser offers one (https or localhost), else the text selected.
  document.querySelectorAll("button[data-copy]").forEach(function (button) {
    button.addEventListener("click", function () {
      var code = document.getElementById(button.getAttribute("data-copy"));
      var done = function () { button.textContent = "Copied"; };
      var select = function () { window.getSelection().selectAllChildren(code); button.textContent = "Selected: Ctrl+C"; };
      if (navigator.clipboard && window.isSecureContext) {
        navigator.clipboard.writeText(code.textContent).then(done, select);
      } else {
        select();
      }
    });
  });
}());
