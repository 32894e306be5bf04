// microdisk: BokehJS (3.9) reads a CSS custom property (--bk-<visual>-<attribute>) before every
// visual attribute it uses, in every paint of every plot (bokeh/bokeh#15286): getComputedStyle(el)
// .getPropertyValue(...) per line colour, width, dash, fill, font..., each a style recalculation
// when the page has changed since the last one.  No stylesheet of this page defines such a
// property (tests/test_app.py checks every sheet, shadow roots included), so the lookup always
// returns "" and Bokeh then takes the model's value: answering "" at once paints the same pixels.
// Measured in headless Chromium: 99 ms of a key press's ~1 s of page work was those lookups.
(function () {
  "use strict";
  const bokeh = window.Bokeh;
  if (!bokeh || typeof bokeh.require !== "function") return;
  let visual = null;
  try {
    visual = bokeh.require("core/visuals/visual");
  } catch (error) {
    return;   // another BokehJS layout: leave it as it is
  }
  const proto = visual && visual.VisualProperties && visual.VisualProperties.prototype;
  if (!proto || typeof proto._get_css_value !== "function") return;
  proto._get_css_value = function () { return ""; };
  window.__md_visual_css = bokeh.version;   // the shim is active (the tests read it)
})();
